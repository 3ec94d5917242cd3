"""Time to plan, and to plan and simulate, each built-in mission (no figures, no files).

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_missions.py``. Median of 3 runs.
"""

from __future__ import annotations

import argparse
import statistics
import time

from geoauv.mission import builtin_missions, load_mission
from geoauv.runner import fly, plan_mission


def main() -> None:
    print("built-in missions: plan (load, decoupling, 401-sample checks) and plan + simulate "
          "(rtol 1e-12, 10 Hz samples), median of 3")
    for name in builtin_missions():
        plan_times, total_times = [], []
        for _ in range(3):
            start = time.perf_counter()
            planned = plan_mission(load_mission(name))
            planned_at = time.perf_counter()
            fly(planned)
            plan_times.append(planned_at - start)
            total_times.append(time.perf_counter() - start)
        duration = planned.plan.duration
        print(f"  {name:<9} {duration:6.0f} s mission: plan {statistics.median(plan_times):6.2f} s,"
              f" plan + simulate {statistics.median(total_times):6.2f} s")


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()
    main()
