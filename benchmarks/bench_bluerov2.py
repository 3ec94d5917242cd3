"""Closed-loop flights of the BlueROV2 Heavy (issue 27): the plan and the controller use the
von Benzon 2022 model (bluerov2-heavy), the flown truth is another published set.

Plans: the shipped inspection transect (bluerov2-transect) and `geoauv plan` routes to
user goals (energy objective over a given total time, 20 % of each limit kept for feedback).
Truths: the model itself, Wu 2018 (bluerov2-heavy-wu2018: 7.8x less surge drag, 2 kg lighter,
positively buoyant) and Wu 2018 with the T200s at 90 % of their thrust. Settings: ideal
20 Hz, feedback noise 1 cm / 0.5 deg, 50 ms latency, 20 ms jitter. Prints one Markdown row
per flight: final and largest tracking error (m, deg), the share of steps with a thruster at
its limit, the largest command relative to its limit, the issue's target (final <= 5 cm and
2 deg, on the way <= 10 cm and 5 deg) and the CPU time per simulated second.

Run: ``.venv/bin/python benchmarks/bench_bluerov2.py [--plans transect,...] [--controls lqr,pd]``
(default lqr: the PD law of docs/control.md holds attitude, depth and surge only, as the
LAUV can; on the BlueROV2 its sway and horizontal position are open loop).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from geoauv.control.flight import FlightSettings, fly
from geoauv.mission import load_mission
from geoauv.planner import RouteSettings, plan_route
from geoauv.runner import Planned, plan_mission
from geoauv.vehicle import Vehicle

MODEL = "bluerov2-heavy"
ROUTES = {  # (start, goal): (position m, Euler deg), total time s
    "plan 0,0,1 -> 3,-2,2.5 yaw 120": (((0, 0, 1), (0, 0, 0)), ((3, -2, 2.5), (0, 0, 120)), 60),
    "plan 0,0,2 -> -2,4,1 yaw -90": (((0, 0, 2), (0, 0, 0)), ((-2, 4, 1), (0, 0, -90)), 60),
}
SETTINGS = {"ideal": {}, "noise 1 cm, 0.5 deg": {"noise": (0.01, 0.5)},
            "latency 50 ms": {"latency_s": 0.05}, "jitter 20 ms": {"jitter_s": 0.02}}


def truths() -> dict[str, Vehicle]:
    wu = Vehicle.load("bluerov2-heavy-wu2018")
    weak = tuple(replace(t, efficiency=0.9) for t in wu.thrusters)
    return {"von Benzon (model)": Vehicle.load(MODEL), "Wu 2018": wu,
            "Wu 2018, T200 at 90 %": replace(wu, thrusters=weak)}


def plans() -> dict[str, Planned]:
    out = {"transect": plan_mission(load_mission("bluerov2-transect"))}
    vehicle = Vehicle.load(MODEL)
    for name, ((p0, e0), (p1, e1), total) in ROUTES.items():
        routed = plan_route(vehicle, (np.array(p0, float), np.radians(e0)),
                            (np.array(p1, float), np.radians(e1)),
                            RouteSettings(objective="energy", total_time=total, margin=0.2,
                                          vehicle_ref=MODEL))
        out[name] = plan_mission(routed.mission)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--plans", default="")
    parser.add_argument("--controls", default="lqr")
    args = parser.parse_args()
    print("| plan | truth | control | setting | final m | final deg | max m | max deg | "
          "saturated | peak/limit | target | CPU s per sim s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for plan_name, planned in plans().items():
        if args.plans and not any(s in plan_name for s in args.plans.split(",")):
            continue
        low, high = planned.vehicle.thrust_limits
        for truth_name, truth in truths().items():
            for control in args.controls.split(","):
                for setting, extra in SETTINGS.items():
                    start = time.process_time()
                    result = fly(planned, truth, FlightSettings(control=control, **extra))
                    cpu = (time.process_time() - start) / planned.plan.duration
                    fe, me = result.final_error, result.max_tracking_error
                    peak = float(np.max(np.maximum(result.commands / high,
                                                   result.commands / low)))
                    ok = (fe["position_m"] <= 0.05 and fe["attitude_deg"] <= 2.0
                          and me["position_m"] <= 0.10 and me["attitude_deg"] <= 5.0)
                    print(f"| {plan_name} | {truth_name} | {control} | {setting} | "
                          f"{fe['position_m']:.4f} | {fe['attitude_deg']:.2f} | "
                          f"{me['position_m']:.4f} | {me['attitude_deg']:.2f} | "
                          f"{100 * result.saturated_fraction:.1f} % | {peak:.3f} | "
                          f"{'met' if ok else '**missed**'} | {cpu:.4f} |", flush=True)


if __name__ == "__main__":
    main()
