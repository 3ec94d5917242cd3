"""Planning time of `geoauv plan` for random goals: median and worst over 100.

Run: ``make bench`` or ``PYTHONPATH=src python benchmarks/bench_planner.py [COUNT]``. Start at
rest at (0, 0, 1) level; goals uniform in x, y in [-2, 2] m, depth [0.5, 2.5] m, pitch
[-30, 30] deg, yaw [-180, 180] deg, roll 0 (the LAUV cannot hold a roll). Planning only
(candidate routes, time scaling), no simulation; the default time-optimal profiles, then the
quintic ones, and the total durations of both. Wall-clock and process CPU time are both
printed: on a shared machine the wall clock also counts the other processes.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from geoauv import Vehicle
from geoauv.planner import RouteSettings, plan_route


def goals(count: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(2026)
    return [(np.r_[rng.uniform(-2, 2, 2), rng.uniform(0.5, 2.5)],
             np.radians([0.0, rng.uniform(-30, 30), rng.uniform(-180, 180)]))
            for _ in range(count)]


def main(count: int = 100) -> None:
    vehicle = Vehicle.load("lauv")
    plan_route(vehicle, ((0, 0, 1.0), (0, 0, 0)), goals(1)[0])  # imports, caches
    for profile in ("time-optimal", "quintic"):
        times, cpu, segments, totals = [], [], [], []
        for goal in goals(count):
            start, start_cpu = time.perf_counter(), time.process_time()
            routed = plan_route(vehicle, ((0, 0, 1.0), (0, 0, 0)), goal,
                                RouteSettings(profile=profile))
            times.append(time.perf_counter() - start)
            cpu.append(time.process_time() - start_cpu)
            segments.append(len(routed.mission.segments))
            totals.append(routed.total)
        print(f"planning {count} random goals (lauv, time objective, {profile}): median "
              f"{1e3 * statistics.median(times):.0f} ms, worst {1e3 * max(times):.0f} ms "
              f"(CPU time of the process: median {1e3 * statistics.median(cpu):.0f} ms, "
              f"worst {1e3 * max(cpu):.0f} ms; load average {os.getloadavg()[0]:.1f}), "
              f"{statistics.mean(segments):.1f} motions per plan, median plan duration "
              f"{statistics.median(totals):.2f} s")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("count", nargs="?", type=int, default=100, help="goals (default 100)")
    main(parser.parse_args().count)
