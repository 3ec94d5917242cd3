"""Simulated seconds per wall-clock second: the compiled core, its Python reference, and
Fossen's PythonVehicleSimulator measured in the same run; then mission 3 plan + proof.

Run: ``make bench`` or ``PYTHONPATH=src python benchmarks/bench_simulate.py [--repeats N]``.
The peer is used from ``../shared/peers/PythonVehicleSimulator`` (relative to the repository)
when present; the line says so when it is not. Compile time of the numba core is reported as
the first call (it is cached on disk: a second process loads it instead).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from geoauv import Vehicle
from geoauv.runner import fly, plan_mission_ref
from geoauv.simulate import Start, relative, simulate

SCENARIOS = {
    "rise from rest, level": dict(thrust=np.zeros(6), euler=(0, 0, 0)),
    "pitched 20 deg, rolled 10 deg, all thrusters on": dict(
        thrust=np.array([-0.8, -0.6, -0.7, -0.5, 0.6, 0.4]), euler=np.radians([10, 20, 0])),
}
REPO = Path(__file__).resolve().parents[1]
# ../shared beside the repository (a worktree under a folder of worktrees: one more level up)
PEERS = [folder / "shared" / "peers" / "PythonVehicleSimulator"
         for folder in (REPO.parent, REPO.parent.parent)]


def median_wall(run, repeats: int) -> float:
    """Median wall time (s) of ``run()`` over ``repeats`` calls."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def peer_speed(repeats: int) -> float | None:
    """x real time of PythonVehicleSimulator's remus100 (autopilot, Euler 50 Hz, 60 s)."""
    found = [p for p in PEERS if (p / "src").is_dir()]
    if not found:
        return None
    src = found[0] / "src"
    sys.path.insert(0, str(src))
    from python_vehicle_simulator.lib.mainLoop import simulate as peer_simulate
    from python_vehicle_simulator.vehicles import remus100

    def run() -> None:
        vehicle = remus100("depthHeadingAutopilot", 30, 50, 1525, 0.5, 170)
        peer_simulate(3000, 0.02, vehicle)

    return 60.0 / median_wall(run, max(1, repeats // 3))


def set_reference(on: bool) -> None:
    if on:
        os.environ["GEOAUV_REFERENCE"] = "1"
    else:
        os.environ.pop("GEOAUV_REFERENCE", None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=7)
    repeats = parser.parse_args().repeats
    vehicle = Vehicle.load("lauv")
    peer = peer_speed(repeats)
    if peer is None:
        print(f"PythonVehicleSimulator not found in {' or '.join(map(str, PEERS))}: "
              f"no peer ratio")
    else:
        print(f"PythonVehicleSimulator remus100, 60 s, Euler 50 Hz + autopilot (from "
              f"{[str(p) for p in PEERS if p.is_dir()][0]}): {peer:8.0f} x real time")
    print(f"LAUV, 60 s simulated, DOP853 rtol 1e-9, 10 Hz output, median of {repeats} runs")
    for name, case in SCENARIOS.items():
        def run(case=case):
            return simulate(vehicle, case["thrust"], 60.0, Start((0, 0, 100.0), case["euler"]),
                            relative(1e-9))

        start = time.perf_counter()
        run()
        first = time.perf_counter() - start
        wall = median_wall(run, repeats)
        set_reference(True)
        ref = median_wall(run, max(1, repeats // 3))
        set_reference(False)
        ratio = f", {60.0 / wall / peer:6.0f} x PythonVehicleSimulator" if peer else ""
        print(f"  {name:<50} compiled {wall * 1e3:7.2f} ms {60.0 / wall:9.0f} x real time"
              f"{ratio}; reference {60.0 / ref:6.0f} x; first call {first:.2f} s")
    mission_times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fly(plan_mission_ref("mission3"))
        mission_times.append(time.perf_counter() - start)
    print(f"mission 3 plan + proof simulation (rtol 1e-12, 72 s): first {mission_times[0]:.3f} s, "
          f"median {statistics.median(mission_times[1:] or mission_times):.3f} s")
    closed_loop(repeats)


def closed_loop(repeats: int) -> None:
    """One closed-loop mission 3 flight at 20 Hz on the truth feedback (issue 12's fly)."""
    from geoauv.control.flight import FlightSettings, Tracker, fly

    planned, truth = plan_mission_ref("mission3"), Vehicle.load("lauv")
    for control, quantize in (("lqr", False), ("pd", False), ("open", False), ("lqr", True)):
        settings = FlightSettings(control=control, quantize=quantize)
        start = time.perf_counter()
        tracker = Tracker(planned, settings)
        prep = time.perf_counter() - start
        fly(planned, truth, settings, tracker)  # the tracker remembers the plan's samples
        cpu = time.process_time()
        wall = median_wall(lambda s=settings, p=tracker: fly(planned, truth, s, p), repeats)
        cpu = (time.process_time() - cpu) / repeats
        label = control + (", quantised powers" if quantize else "")
        print(f"closed loop mission 3, {label}, 20 Hz, truth feedback: prepare (feedforward, "
              f"plan, gains; once per plan) {prep * 1e3:.0f} ms, flight {wall * 1e3:.1f} ms "
              f"wall, {cpu * 1e3:.1f} ms CPU")
    noisy = FlightSettings(jitter_s=0.03, noise=(0.005, 0.2), seed=1)
    tracker = Tracker(planned, noisy)
    wall = median_wall(lambda: fly(planned, truth, noisy, tracker), repeats)
    print(f"closed loop mission 3, lqr, 20 Hz, truth feedback with 30 ms jitter and noise: "
          f"flight {wall * 1e3:.1f} ms")
    for control, imu in (("lqr", "gyro1"), ("lqr", "imu3"), ("pd", "gyro1")):
        onboard = FlightSettings(control=control, feedback="onboard", imu=imu)
        tracker = Tracker(planned, onboard)
        fly(planned, truth, onboard, tracker)  # the tracker remembers the plan's samples
        start = time.process_time()
        wall = median_wall(lambda s=onboard, p=tracker: fly(planned, truth, s, p), repeats)
        cpu = (time.process_time() - start) / repeats
        print(f"closed loop mission 3, {control}, 20 Hz, onboard feedback ({imu}, compiled "
              f"loop): flight {wall * 1e3:.1f} ms wall, {cpu * 1e3:.1f} ms CPU")


if __name__ == "__main__":
    main()
