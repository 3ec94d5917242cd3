"""Random goals planned and flown closed loop: does each plan keep its margin, and how does
the feedback fly it on the nominal and on the identified vehicle?

Run: ``PYTHONPATH=src python benchmarks/bench_planner_flights.py [COUNT [PROFILE]]`` (default
50 goals, time-optimal profiles; ``quintic`` for the smooth ones).
Goals as in bench_planner.py (x, y in [-2, 2] m, depth [0.5, 2.5] m, pitch +-30 deg, any
yaw, from rest level at 1 m). Each is planned on lauv.toml with a thrust margin of 0.2 and
flown by the LQR of docs/control.md at 20 Hz on three (plan model, truth) pairs:

* ``lauv`` on ``lauv`` (the nominal truth: the controller knows the vehicle it flies);
* ``lauv`` on ``lauv-as-built`` (the identified vehicle, not the one planned with);
* ``lauv-as-built`` on ``lauv-as-built`` (planned and controlled on the identified model: the
  same goals without the model mismatch, to tell the plan's part of the saturation from the
  mismatch's).

Per goal: the plan's duration, its peak thrust share (the largest |u| / limit of the flight's
feedforward allocation, which must be <= 1 - margin), then per pair the final error, the
share of the command steps with a thruster at its limit, and within tolerance or not (5 cm,
2 deg). A goal whose attitudes cannot be held with the margin is refused (and counted).
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np

from geoauv import Vehicle
from geoauv.control.flight import FlightSettings, Tracker, fly
from geoauv.planner import RouteSettings, Unreachable, plan_route
from geoauv.runner import plan_mission

START = ((0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
MARGIN = 0.2
PAIRS = (("lauv", "lauv"), ("lauv", "lauv-as-built"), ("lauv-as-built", "lauv-as-built"))


def peak_share(tracker: Tracker) -> float:
    """Largest |u| / limit of the feedforward thrusts the flight allocates from the plan."""
    ff, alloc = tracker.feedforward, tracker.allocator
    return float(np.maximum(ff / alloc.high, ff / alloc.low).max())


def main(count: int = 50, profile: str = "time-optimal") -> None:
    vehicles = {name: Vehicle.load(name) for pair in PAIRS for name in pair}
    rng = np.random.default_rng(2026)
    within = dict.fromkeys(PAIRS, 0)
    saturated = {pair: [] for pair in PAIRS}
    finals = {pair: [] for pair in PAIRS}
    flown, refused, peaks = 0, 0, []
    print("| goal | plan (s) | peak thrust / limit | "
          + " | ".join(f"{m} on {t}: final error (m, deg), saturated" for m, t in PAIRS) + " |")
    print("|---|---|---|" + "---|" * len(PAIRS))
    for _ in range(count):
        goal = (np.r_[rng.uniform(-2, 2, 2), rng.uniform(0.5, 2.5)],
                np.radians([0.0, rng.uniform(-30, 30), rng.uniform(-180, 180)]))
        where = (", ".join(f"{v:.2f}" for v in goal[0])
                 + f"; {np.degrees(goal[1][1]):.0f}, {np.degrees(goal[1][2]):.0f}")
        cells, total, peak = [], None, None
        for model, truth in PAIRS:
            try:
                routed = plan_route(vehicles[model], START, goal,
                                    RouteSettings(margin=MARGIN, profile=profile))
            except Unreachable as exc:
                cells.append(f"refused ({str(exc)[17:70]})")
                continue
            planned = plan_mission(routed.mission, vehicles[model])
            tracker = Tracker(planned, FlightSettings())
            if model == "lauv":
                total, peak = routed.total, peak_share(tracker)
            result = fly(planned, vehicles[truth], FlightSettings(), tracker)
            fe = result.final_error
            ok = result.flight == "within tolerance"
            within[(model, truth)] += ok
            saturated[(model, truth)].append(result.saturated_fraction)
            finals[(model, truth)].append(fe["position_m"])
            cells.append(f"{fe['position_m']:.3f}, {fe['attitude_deg']:.2f}, "
                         f"{100 * result.saturated_fraction:.0f} %{'' if ok else ' (off)'}")
        if peak is None:
            refused += 1
        else:
            flown += 1
            peaks.append(peak)
        print(f"| {where} | {'-' if total is None else f'{total:.1f}'} | "
              f"{'-' if peak is None else f'{peak:.4f}'} | " + " | ".join(cells) + " |",
              flush=True)
    print(f"\n{flown} of {count} goals planned on lauv with margin {MARGIN:g} ({refused} "
          f"refused: not holdable with the margin); peak thrust / limit of the feedforward: "
          f"worst {max(peaks):.4f} (bound {1 - MARGIN:g})")
    for pair in PAIRS:
        if finals[pair]:
            print(f"{pair[0]} on {pair[1]}: {within[pair]} of {len(finals[pair])} within "
                  f"tolerance; final position error median {statistics.median(finals[pair]):.3f}"
                  f" m, worst {max(finals[pair]):.3f} m; saturated steps median "
                  f"{100 * statistics.median(saturated[pair]):.0f} %, worst "
                  f"{100 * max(saturated[pair]):.0f} %")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("count", nargs="?", type=int, default=50, help="goals (default 50)")
    parser.add_argument("profile", nargs="?", default="time-optimal",
                        choices=("time-optimal", "quintic", "cubic"),
                        help="the planner's time scaling (default time-optimal)")
    options = parser.parse_args()
    main(options.count, options.profile)
