"""The reference counts one compiled flight of mission 3 executes: numba's NRT_incref and
NRT_decref, each an atomic add, a figure of the kernels' argument plumbing that does not
depend on the machine's load (issue 25: they were 63 % of an onboard flight's time).

Run: ``PYTHONPATH=src python benchmarks/bench_refcounts.py [--control lqr|pd|open]
[--feedback onboard|truth] [--imu gyro1|imu3]``. With ``NUMBA_DEBUG_NRT=1`` numba's runtime
prints a line at each count (the cached kernels call the runtime's own functions: nothing
compiles again); a flight's counts are those of a process flying it twice after a warm-up
flight less those of one flying it once. About a minute (millions of lines are printed).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys


def fly(control: str, feedback: str, imu: str, flights: int) -> None:
    """A warm-up flight, then ``flights`` more (the child process)."""
    from geoauv import Vehicle
    from geoauv.control.flight import FlightSettings, Tracker, fly
    from geoauv.runner import plan_mission_ref

    planned, truth = plan_mission_ref("mission3"), Vehicle.load("lauv")
    settings = FlightSettings(control=control, feedback=feedback, imu=imu)
    tracker = Tracker(planned, settings)
    for _ in range(1 + flights):
        fly(planned, truth, settings, tracker)


def counts(options: argparse.Namespace, flights: int) -> tuple[int, int]:
    """(increfs, decrefs) of a child process flying ``flights`` after its warm-up."""
    command = [sys.executable, __file__, "--control", options.control, "--feedback",
               options.feedback, "--imu", options.imu, "--child", str(flights)]
    child = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                             env={**os.environ, "NUMBA_DEBUG_NRT": "1"})
    incref = decref = 0
    for line in child.stdout:
        if line.startswith(b"*** NRT_Incref"):
            incref += 1
        elif line.startswith(b"*** NRT_Decref"):
            decref += 1
    if child.wait() != 0:
        raise SystemExit(f"the flight failed: {' '.join(command)}")
    return incref, decref


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--control", default="lqr", choices=("lqr", "pd", "open"))
    parser.add_argument("--feedback", default="onboard", choices=("onboard", "truth"))
    parser.add_argument("--imu", default="gyro1", choices=("gyro1", "imu3"))
    parser.add_argument("--child", type=int, default=0, help=argparse.SUPPRESS)
    options = parser.parse_args()
    if options.child:
        fly(options.control, options.feedback, options.imu, options.child)
        return
    (inc1, dec1), (inc2, dec2) = counts(options, 1), counts(options, 2)
    print(f"mission 3, {options.control} on {options.feedback} feedback ({options.imu}): "
          f"{inc2 - inc1:,} increfs, {dec2 - dec1:,} decrefs a flight")


if __name__ == "__main__":
    main()
