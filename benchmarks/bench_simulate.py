"""Simulated seconds per wall-clock second for the LAUV: 60 s of full dynamics at rtol 1e-9.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_simulate.py``. Prints one line per
scenario with the median of several repetitions.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from geoauv import Vehicle
from geoauv.simulate import simulate

SCENARIOS = {
    "rise from rest, level": dict(thrust=np.zeros(6), euler=(0, 0, 0)),
    "pitched 20 deg, rolled 10 deg, all thrusters on": dict(
        thrust=np.array([-0.8, -0.6, -0.7, -0.5, 0.6, 0.4]), euler=np.radians([10, 20, 0])),
}


def measure(vehicle: Vehicle, thrust: np.ndarray, euler, repeats: int = 7) -> tuple[float, int]:
    """Median wall time (s) of a 60 s simulation, and its number of samples."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        res = simulate(vehicle, thrust, 60.0, (0, 0, 100.0), euler, rtol=1e-9)
        times.append(time.perf_counter() - start)
    return statistics.median(times), res.t.size


def main() -> None:
    vehicle = Vehicle.load("lauv")
    print("LAUV, 60 s simulated, DOP853 rtol 1e-9, 10 Hz output, median of 7 runs")
    for name, case in SCENARIOS.items():
        wall, _ = measure(vehicle, case["thrust"], case["euler"])
        print(f"  {name:<50} {wall * 1e3:8.1f} ms  {60.0 / wall:8.0f} x real time")


if __name__ == "__main__":
    main()
