"""Closed-loop flights of the issue-12 table: missions 1 and 3 and a planned route, at 20 Hz
zero-order hold, on six truth vehicles, under LQR with truth and onboard feedback and open loop.

Run: ``.venv/bin/python benchmarks/bench_control.py [--modes lqr+truth,open+truth,...]
[--plans mission1,...] [--truths nominal,...] [--imu gyro1|imu3] [--seeds N]``. Prints one
Markdown row per flight (onboard: one per sensor-noise seed):
final error and maximum tracking error (m, deg), the largest depth error, the share of steps
with a thruster at its limit, the largest command relative to its limit, and whether the
issue's targets are met (lqr+truth: final <= 5 cm and 2 deg, max <= 10 cm and 5 deg;
lqr+onboard: attitude <= 3 deg and depth <= 5 cm throughout).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from geoauv.control.flight import FlightSettings, errors, fly
from geoauv.mission import load_mission
from geoauv.planner import RouteSettings, plan_route
from geoauv.runner import Planned, plan_mission
from geoauv.vehicle import Vehicle

ROUTE = ((0.0, 0.0, 1.0), (0.0, 0.0, 0.0)), ((3.0, -2.0, 2.5), (0.0, 10.0, 120.0))
ROUTE_PREFIX = "plan "  # the route's name in the tables: plan FROM -> TO, as typed
ROUTE_MARGIN = 0.2  # what `geoauv plan` keeps free for feedback when a controller flies it


def truths(model: Vehicle) -> dict[str, Vehicle]:
    """The issue's six truth vehicles, each one change from the planning model."""
    weak = tuple(replace(t, efficiency=0.95) if k == 4 else t
                 for k, t in enumerate(model.thrusters))
    return {
        "nominal": model,
        "CB 1 mm starboard": replace(model, center_of_buoyancy=(
            model.center_of_buoyancy[0], model.center_of_buoyancy[1] + 0.001,
            model.center_of_buoyancy[2])),
        "translational drag x 0.5": replace(model, drag=np.r_[model.drag[:3] * 0.5,
                                                              model.drag[3:]]),
        "rotational drag (0.0012, 0.0033, 0.0024)": replace(
            model, drag=np.r_[model.drag[:3], 0.0012, 0.0033, 0.0024]),
        "buoyancy + 1 %": replace(model, buoyancy=model.buoyancy * 1.01),
        "thruster 5 at 0.95": replace(model, thrusters=weak),
    }


def plans() -> dict[str, Planned]:
    out = {name: plan_mission(load_mission(name)) for name in ("mission1", "mission3")}
    vehicle = Vehicle.load("lauv")
    (p0, e0), (p1, e1) = ROUTE
    routed = plan_route(vehicle, (p0, np.radians(e0)), (p1, np.radians(e1)),
                        RouteSettings(margin=ROUTE_MARGIN))
    out[f"{ROUTE_PREFIX}0,0,1,0,0,0 -> 3,-2,2.5,0,10,120"] = plan_mission(routed.mission)
    return out


PLANS_HELP = ("the plans to fly, comma-separated parts of their names: mission1, mission3, "
              "route (the planner's route, 'plan 0,0,1,0,0,0 -> 3,-2,2.5,0,10,120'); default all")


def chosen_plans(parser: argparse.ArgumentParser, selection: str) -> dict[str, Planned]:
    """The plans whose names hold a part of the comma-separated ``selection`` ("route": the
    planner's route), all for an empty one; a selection that matches none is a usage error."""
    wanted = [ROUTE_PREFIX if s == "route" else s for s in selection.split(",") if s]
    chosen = {name: p for name, p in plans().items()
              if not wanted or any(s in name for s in wanted)}
    if not chosen:
        parser.error(f"--plans {selection}: no plan has that in its name (expected mission1, "
                     "mission3 or route)")
    return chosen


def verdict(mode: str, fe: dict, me: dict) -> str:
    if mode == "lqr+truth":
        ok = (fe["position_m"] <= 0.05 and fe["attitude_deg"] <= 2.0
              and me["position_m"] <= 0.10 and me["attitude_deg"] <= 5.0)
    elif mode.endswith("+onboard"):
        ok = me["attitude_deg"] <= 3.0 and me["depth_m"] <= 0.05
    else:
        return "(open loop)" if mode.startswith("open") else "(no target)"
    return "met" if ok else "**missed**"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--modes", default="lqr+truth,lqr+onboard,open+truth")
    parser.add_argument("--plans", default="", help=PLANS_HELP)
    parser.add_argument("--truths", default="")
    parser.add_argument("--imu", default="gyro1")
    parser.add_argument("--seeds", type=int, default=1,
                        help="onboard flights: one per sensor-noise seed 0..N-1 (default 1)")
    args = parser.parse_args()
    all_plans = chosen_plans(parser, args.plans)
    print("| plan | truth | control + feedback | seed | final m | final deg | max m | max deg | "
          "max depth m | saturated | peak/limit | target | run s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for plan_name, planned in all_plans.items():
        low, high = planned.vehicle.thrust_limits
        for truth_name, truth in truths(planned.vehicle).items():
            if args.truths and not any(s in truth_name for s in args.truths.split(",")):
                continue
            for mode, seed in ((m, s) for m in args.modes.split(",")
                               for s in range(args.seeds if m.endswith("onboard") else 1)):
                control, feedback = mode.split("+")
                start = time.perf_counter()
                result = fly(planned, truth, FlightSettings(control=control, feedback=feedback,
                                                            imu=args.imu, seed=seed))
                took = time.perf_counter() - start
                fe, me = result.final_error, result.max_tracking_error
                peak = float(np.max(np.maximum(result.commands / high, result.commands / low)))
                _, att, depth = errors(result.plan_pose, result.states)
                label = f"{mode} ({args.imu})" if feedback == "onboard" else mode
                print(f"| {plan_name} | {truth_name} | {label} | {seed} | {fe['position_m']:.4f} | "
                      f"{fe['attitude_deg']:.2f} | {me['position_m']:.4f} | "
                      f"{me['attitude_deg']:.2f} | {depth.max():.4f} | "
                      f"{100 * result.saturated_fraction:.1f} % | {peak:.3f} | "
                      f"{verdict(mode, fe, me)} | {took:.1f} |", flush=True)


if __name__ == "__main__":
    main()
