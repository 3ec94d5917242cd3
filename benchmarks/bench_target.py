"""Mission 3 planned to a success target P, then checked by an independent `geoauv robust` run.

Run: ``PYTHONPATH=src python benchmarks/bench_target.py [UNCERTAINTY [P [WORKERS]]]``
(default ``vehicles/lauv-uncertainty.toml``, P = 0.95, 2 workers).

1. ``geoauv mission run mission3 --robust UNCERTAINTY --success P --samples 1000 --workers W``
   (seed 0): whether P is reached, the plan chosen, its duration against the nominal 72 s,
   candidates, flights, wall clock and CPU time of the search.
2. When reached: ``geoauv robust DIR/mission.toml --samples 1000 --seed 1 --control lqr``
   on the written mission: robust's success rate (final error only) and the search's rule
   (with 10 cm / 5 deg on the way, from samples.csv; a surfaced flight of mission 3 is off
   by more than 10 cm, its path stays 0.37 m deep or more).
3. The bound from the thrust spread alone: per sample the least stretch of a plan that its
   own delivered thrust (efficiency times the lesser of its and the model's limit, best
   allocation, its own dynamics) can fly; the 95th percentile over 1000 samples (inf when
   more than 5 % cannot hold an attitude of the plan at any speed), for the nominal mission
   and for the chosen plan.
"""

from __future__ import annotations

import argparse
import csv
import json
import resource
import tempfile
import time
from pathlib import Path

from geoauv.cli import main
from geoauv.robust import FlightOptions, Job
from geoauv.robust.target import scaling_bound
from geoauv.robust.uncertainty import load_uncertainty


def cpu_s() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def bound(mission: str, uncertainty: str) -> str:
    job = Job(mission, None, None, load_uncertainty(uncertainty),
              FlightOptions("lqr"), 0)
    b = scaling_bound(job, 1000)
    return (f"stretch {b['stretch']:.3g} of {b['plan_duration_s']:.1f} s -> "
            f"{b['duration_s']:.1f} s; {b['cannot_hold_share']:.1%} cannot hold an attitude "
            f"of the plan at any speed")


def main_bench(uncertainty: str, target: float, workers: int) -> None:
    out = Path(tempfile.mkdtemp(prefix="bench-target-"))
    wall, cpu = time.perf_counter(), cpu_s()
    code = main(["mission", "run", "mission3", "--robust", uncertainty, "--success",
                 f"{target:g}", "--samples", "1000", "--workers", str(workers),
                 "--out", str(out / "target")])
    wall, cpu = time.perf_counter() - wall, cpu_s() - cpu
    data = json.loads((out / "target" / "summary.json").read_text())
    print(f"search: exit {code}, {data['evaluation_count']} candidates, "
          f"{data['samples_used']} flights, {wall:.1f} s wall clock, {cpu:.1f} s CPU "
          f"({workers} workers)")
    for e in sorted(data["evaluations"], key=lambda e: e["duration_s"]):
        print(f"  {e['label']:<16} {e['duration_s']:7.2f} s  {e['successes']:4d}/"
              f"{e['samples']:<4d} {e['success_rate']:.3f} [{e['wilson_95'][0]:.3f}, "
              f"{e['wilson_95'][1]:.3f}] {e['decision']}")
    print(f"nominal mission 3: {data['nominal']['duration_s']:.1f} s, margin left "
          f"{data['nominal']['thrust_margin']:.3f}; bound: {bound('mission3', uncertainty)}")
    print(f"figure: {out / 'target' / 'tradeoff.png'}")
    if not data["reached"]:
        print(f"not reached: {data['why']}")
        return
    chosen = out / "target" / "mission.toml"
    print(f"chosen: {data['chosen']['label']}, {data['chosen']['duration_s']:.2f} s (added "
          f"{data['added_duration_s']:+.2f} s); bound on it: {bound(str(chosen), uncertainty)}")
    wall = time.perf_counter()
    main(["robust", str(chosen), "--samples", "1000", "--seed", "1", "--control", "lqr",
          "--uncertainty", uncertainty, "--workers", str(workers), "--paths", "0",
          "--out", str(out / "check")])
    check = json.loads((out / "check" / "summary.json").read_text())
    with open(out / "check" / "samples.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    strict = sum(float(r["success"]) and float(r["max_position_m"]) <= 0.10
                 and float(r["max_attitude_deg"]) <= 5.0 for r in rows) / len(rows)
    print(f"independent check (seed 1, 1000 flights, {time.perf_counter() - wall:.1f} s): "
          f"robust's success {check['success_rate']:.1%}, with the search's rule "
          f"{strict:.1%}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("uncertainty", nargs="?", default="vehicles/lauv-uncertainty.toml",
                        help="the uncertainty file (default vehicles/lauv-uncertainty.toml)")
    parser.add_argument("success", nargs="?", type=float, default=0.95,
                        help="the success target P (default 0.95)")
    parser.add_argument("workers", nargs="?", type=int, default=2, help="processes (default 2)")
    options = parser.parse_args()
    main_bench(options.uncertainty, options.success, options.workers)
