"""Planning time of `geoauv plan` for random goals: median and worst over 100.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_planner.py [COUNT]``. Start at rest
at (0, 0, 1) level; goals uniform in x, y in [-2, 2] m, depth [0.5, 2.5] m, pitch [-30, 30]
deg, yaw [-180, 180] deg, roll 0. Planning only (route, time scaling), no simulation.
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np

from geoauv import Vehicle
from geoauv.planner import plan_route


def main(count: int = 100) -> None:
    vehicle = Vehicle.load("lauv")
    rng = np.random.default_rng(2026)
    times, segments = [], []
    for _ in range(count):
        goal = (np.r_[rng.uniform(-2, 2, 2), rng.uniform(0.5, 2.5)],
                np.radians([0.0, rng.uniform(-30, 30), rng.uniform(-180, 180)]))
        start = time.perf_counter()
        routed = plan_route(vehicle, ((0, 0, 1.0), (0, 0, 0)), goal)
        times.append(time.perf_counter() - start)
        segments.append(len(routed.mission.segments))
    print(f"planning {count} random goals (lauv, time objective): median "
          f"{statistics.median(times):.2f} s, worst {max(times):.2f} s, "
          f"{statistics.mean(segments):.1f} motions per plan on average")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100)
