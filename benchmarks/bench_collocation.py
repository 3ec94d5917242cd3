"""The decoupling route against the optimum of the full dynamics, over random goals.

Run: ``PYTHONPATH=src python benchmarks/bench_collocation.py [COUNT] [--old-src DIR]``.
Goals as in bench_planner.py (seed 2027, COUNT default 20, closer: x, y in [-1.5, 1.5] m),
thrust margin 0. For each: the time of the decoupling route (time-optimal profiles), the
collocation optimum (geoauv.collocation, warm-started from it) with IPOPT's status and
iterations and the open-loop end error of its thrust table, and, with --old-src (a checkout
of the previous planner's ``src``), the time the previous planner gives (run in a subprocess
from that source, which also writes its plans as mission files). The plans with kinematic
motions -- the previous planner's and the decoupling route -- are then flown closed loop (the
LQR of docs/control.md at 20 Hz) on ``lauv-as-built``: final position error and whether it
ends within the 5 cm / 2 deg tolerance. Prints a markdown table (docs/planner.md).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
import tomllib

import numpy as np

from geoauv import Vehicle
from geoauv.collocation import optimum
from geoauv.control.flight import FlightSettings, fly
from geoauv.errors import PlanError
from geoauv.mission import Mission, parse_mission
from geoauv.planner import plan_route
from geoauv.runner import plan_mission

START = ((0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
OLD = """
import json, sys
import numpy as np
from geoauv import Vehicle
from geoauv.planner import plan_route
v = Vehicle.load("lauv")
goals = json.loads(sys.argv[1])
routes = [plan_route(v, ((0, 0, 1.0), (0, 0, 0)), (np.array(g[:3]), np.array(g[3:])))
          for g in goals]
print(json.dumps([[r.total, r.mission.to_toml()] for r in routes]))
"""


def goals(count: int) -> list[np.ndarray]:
    rng = np.random.default_rng(2027)
    return [np.r_[rng.uniform(-1.5, 1.5, 2), rng.uniform(0.5, 2.0),
                  np.radians([0.0, rng.uniform(-30, 30), rng.uniform(-180, 180)])]
            for _ in range(count)]


def old_plans(source: str, targets: list[np.ndarray]) -> list[tuple[float, Mission | None]]:
    out = subprocess.run([sys.executable, "-c", OLD, json.dumps([g.tolist() for g in targets])],
                         capture_output=True, text=True, env={"PYTHONPATH": source},
                         check=True)
    return [(total, parse_mission(tomllib.loads(text), "previous planner"))
            for total, text in json.loads(out.stdout)]


def flown(mission: Mission | None, vehicle: Vehicle, truth: Vehicle) -> str:
    """'0.012 m, ok' / '0.08 m, off': the mission flown closed loop on the truth."""
    if mission is None:
        return "-"
    result = fly(plan_mission(mission, vehicle), truth, FlightSettings())
    ok = "ok" if result.flight == "within tolerance" else "off"
    return f"{result.final_error['position_m']:.3f} m, {ok}"


def main(count: int, old_src: str | None) -> None:
    vehicle, truth = Vehicle.load("lauv"), Vehicle.load("lauv-as-built")
    targets = goals(count)
    old = old_plans(old_src, targets) if old_src else [(float("nan"), None)] * count
    print("| goal (x, y, z m; pitch, yaw deg) | previous planner (s) | decoupling route (s) "
          "| collocation optimum (s) | route / optimum | IPOPT (iterations) | optimum open "
          "loop: end error (m) | previous flown | route flown | solve (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    ratios, converged, solves = [], 0, []
    for goal, (before, old_mission) in zip(targets, old, strict=True):
        routed = plan_route(vehicle, START, (goal[:3], goal[3:]))
        began = time.perf_counter()
        try:
            best = optimum(vehicle, routed.mission.plan())
            cells = (f"{best.duration:.2f}", f"{routed.total / best.duration:.2f}",
                     f"{best.solver_status} ({best.iterations})", f"{best.end_error_m:.3f}")
            ratios.append(routed.total / best.duration)
            converged += 1
        except PlanError as exc:
            cells = ("-", "-", str(exc)[14:70], "-")
        solves.append(time.perf_counter() - began)
        where = (f"{goal[0]:.2f}, {goal[1]:.2f}, {goal[2]:.2f}; "
                 f"{np.degrees(goal[4]):.0f}, {np.degrees(goal[5]):.0f}")
        print(f"| {where} | {before:.2f} | {routed.total:.2f} | " + " | ".join(cells)
              + f" | {flown(old_mission, vehicle, truth)} | "
              f"{flown(routed.mission, vehicle, truth)} | {solves[-1]:.0f} |", flush=True)
    print(f"\nIPOPT converged (Solve_Succeeded) on {converged} of {count} goals; solve time "
          f"median {np.median(solves):.0f} s")
    if ratios:
        print(f"route / optimum: median {np.median(ratios):.2f}, range {min(ratios):.2f} to "
              f"{max(ratios):.2f} over {len(ratios)} solved goals")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("count", nargs="?", type=int, default=20, help="goals (default 20)")
    parser.add_argument("--old-src", metavar="DIR",
                        help="another tree's src/ whose planner is flown beside this one")
    options = parser.parse_args()
    main(options.count, options.old_src)
