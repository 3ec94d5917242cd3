"""Start-up of the command: `geoauv --help` and `geoauv SUB --help`, median of 5 runs each;
then `geoauv mission run mission3 --rate 0 --control open`'s reported times.

Run: ``.venv/bin/python benchmarks/bench_startup.py [--repeats N] [--skip-help]``. Prints the
wall time of each (a fresh process each run, as a user types it) and, independent of the
machine's load, which of the heavy packages (numba, scipy, sympy, matplotlib, toppra, casadi,
aiohttp, dask) each imported: none should (the target, on an idle 2-core machine, is
<= 0.5 s). For mission 3's continuous proof: the medians of the start-up (numba and its cached
kernels, geoauv.kernels), planning and flight times the command reports (--json), and of
planning + flight (the target: <= 0.2 s).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time

HEAVY = ("numba", "scipy", "sympy", "matplotlib", "toppra", "casadi", "aiohttp", "dask")
COMMANDS = ([], ["vehicle"], ["simulate"], ["connection"], ["dvf"], ["mission"],
            ["mission", "run"], ["mission", "fly"], ["plan"], ["identify"],
            ["identify", "vehicle"], ["vehicle-sim"], ["station"], ["replay"], ["log"],
            ["robust"])


def heavy_imports(command: list[str]) -> list[str]:
    """The heavy top-level packages `python -X importtime -m geoauv COMMAND --help` imports."""
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "geoauv", *command,
                           "--help"], capture_output=True, text=True, check=True)
    names = {line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines()}
    return [h for h in HEAVY if h in names]


def wall_time(command: list[str], repeats: int) -> tuple[float, float]:
    """Median wall time and median CPU time (user + system, less sensitive to a loaded
    machine) of `python -m geoauv COMMAND --help` over ``repeats`` fresh processes."""
    times, cpus = [], []
    for _ in range(repeats):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "geoauv", *command, "--help"],
                       capture_output=True, check=True)
        times.append(time.perf_counter() - start)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return statistics.median(times), statistics.median(cpus)


MISSION_RUN = ["mission", "run", "mission3", "--rate", "0", "--control", "open",
               "--no-figures", "--json"]


def mission_run_times(repeats: int) -> dict[str, float]:
    """Medians over ``repeats`` fresh processes of the start-up, planning and flight times
    (s) `mission run mission3 --rate 0 --control open --json` reports, and of their sum."""
    import json
    import tempfile

    runs = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as folder:
            proc = subprocess.run([sys.executable, "-m", "geoauv", "--quiet", *MISSION_RUN,
                                   "--out", f"{folder}/m3"], capture_output=True, text=True,
                                  check=True)
        data = json.loads(proc.stdout)
        runs.append({"startup_s": data["startup_s"], "planning_s": data["planning_s"],
                     "flight_s": data["flight_s"],
                     "planning + flight": data["planning_s"] + data["flight_s"]})
    return {key: statistics.median(r[key] for r in runs) for key in runs[0]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--skip-help", action="store_true", help="only the mission run times")
    args = parser.parse_args()
    load = os.getloadavg()[0]
    print(f"geoauv SUB --help, median of {args.repeats} fresh processes (1-minute load "
          f"{load:.1f} on {os.cpu_count()} cores)")
    for command in [] if args.skip_help else COMMANDS:
        heavy = heavy_imports(command)
        wall, cpu = wall_time(command, args.repeats)
        print(f"  geoauv {' '.join(command + ['--help']):<28} {wall:6.3f} s wall, {cpu:6.3f} s "
              f"CPU   heavy imports: {', '.join(heavy) or 'none'}")
    times = mission_run_times(args.repeats)
    print(f"geoauv {' '.join(MISSION_RUN)}, median of {args.repeats} fresh processes (1-minute "
          f"load now {os.getloadavg()[0]:.1f}):")
    print("  " + ", ".join(f"{key} {value:.3f} s" for key, value in times.items()))


if __name__ == "__main__":
    main()
