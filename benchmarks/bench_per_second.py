"""CPU time per simulated second on the LAUV and on the BlueROV2 Heavy (issue 27, point 7).

For mission 3 (LAUV, flown on lauv-as-built) and bluerov2-transect (BlueROV2, flown on
bluerov2-heavy-wu2018): planning (plan_mission: decoupling, time scaling, checks), the
continuous proof (runner.fly, DOP853 rtol 1e-12) and one 20 Hz LQR flight on the truth
(control.flight.fly: the gains' design and the compiled loop), each the median CPU time of
``--repeats`` after one warm-up, divided by the plan's duration. CPU time (process_time), so
that other processes on a shared machine count less; they still do (caches, frequency).

Run: ``.venv/bin/python benchmarks/bench_per_second.py [--repeats 3]``
"""

from __future__ import annotations

import argparse
import statistics
import time

from geoauv.control.flight import FlightSettings, fly
from geoauv.mission import load_mission
from geoauv.runner import fly as prove
from geoauv.runner import plan_mission
from geoauv.vehicle import Vehicle

CASES = (("mission3", "lauv-as-built"), ("bluerov2-transect", "bluerov2-heavy-wu2018"))


def cpu(work, repeats: int) -> float:
    work()
    times = []
    for _ in range(repeats):
        start = time.process_time()
        work()
        times.append(time.process_time() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print("| mission (truth) | duration s | plan ms/s | proof ms/s | LQR flight ms/s |")
    print("|---|---|---|---|---|")
    for name, truth_name in CASES:
        mission, truth = load_mission(name), Vehicle.load(truth_name)
        planned = plan_mission(mission)
        d = planned.plan.duration
        plan = cpu(lambda m=mission: plan_mission(m), args.repeats)
        proof = cpu(lambda p=planned: prove(p), args.repeats)
        flight = cpu(lambda p=planned, t=truth: fly(p, t, FlightSettings()), args.repeats)
        print(f"| {name} ({truth_name}) | {d:.0f} | {1e3 * plan / d:.2f} | "
              f"{1e3 * proof / d:.2f} | {1e3 * flight / d:.2f} |", flush=True)


if __name__ == "__main__":
    main()
