"""``geoauv plan``: find a feasible, fast plan from a start to a goal, write it, fly it."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import TYPE_CHECKING

from geoauv import kernels
from geoauv.commands.args import (
    add_out_argument,
    add_vehicle_argument,
    emit_json,
    number,
    parse_indices,
    parse_pose,
)
from geoauv.commands.flight_args import (
    DEFAULT_SAMPLE_RATE_HZ,
    add_flight_arguments,
    check_flight_args,
    fly_from_args,
    given_flight_options,
    print_flight,
    tolerance,
)
from geoauv.commands.target_args import add_target_arguments, route_to_target, wants_target
from geoauv.errors import InputError, attributed
from geoauv.jsontext import write_json
from geoauv.options import DEFAULT_RTOL, FLIGHT_RTOL, PROFILE_CHOICES
from geoauv.output import OutputFolder
from geoauv.progress import stages
from geoauv.ranges import DURATION_S, RTOL, SAMPLE_RATE_HZ, Range

if TYPE_CHECKING:  # imported when a plan is made, not for --help
    from geoauv.planner import PlannedRoute
    from geoauv.vehicle import Vehicle

DEFAULT_OUT = "runs/plan"
SEGMENT_DURATION_S = 30.0  # the comparison plan's fixed duration per motion


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plan", help="plan a path from a start to a goal by itself, then fly it in simulation",
        description="Find a concatenation of kinematic motions (decoupling fields of the "
        "thrusters that remain) from rest at the start to rest at the goal, each realizable "
        "against gravity and buoyancy and inside the thrust limits, in the least time the "
        "limits allow (or, with --objective energy, with the least thrust energy for a given "
        "total time). Writes DIR/plan.toml (a mission file `geoauv mission run` accepts) and "
        "flies it on the --truth vehicle at --rate Hz under --control (default lqr): the same "
        "outputs as `mission run`. An unreachable goal is explained, with "
        "the nearest goal that can be reached. Method and limits: docs/planner.md.",
        epilog="example: geoauv plan --from 0,0,1,0,0,0 --to 2,1,1.5,0,0,90 --out runs/plan")
    add_vehicle_argument(p)
    p.add_argument("--from", dest="start", required=True, metavar="x,y,z,roll,pitch,yaw",
                   help="start pose at rest: metres and degrees (zyx; z down)")
    p.add_argument("--to", dest="goal", required=True, metavar="x,y,z,roll,pitch,yaw",
                   help="goal pose at rest: metres and degrees")
    p.add_argument("--failed-thrusters", metavar="LIST",
                   help="thrusters (1-based, vehicle file order) that have failed")
    p.add_argument("--objective", choices=("time", "energy"), default="time",
                   help="time: shortest durations; energy: least integral of u^2 for "
                   "--total-time (default: time)")
    p.add_argument("--total-time", type=number(TOTAL_S), metavar="S",
                   help="total duration for --objective energy (default: twice the least time)")
    p.add_argument("--profile", choices=PROFILE_CHOICES,
                   help="time profile of each motion: time-optimal (fastest inside the "
                   "limits, piecewise quadratic; default for --objective time), quintic "
                   "(smooth, default for --objective energy) or cubic")
    p.add_argument("--thrust-margin", type=number(MARGIN), metavar="F",
                   help="share of each thrust limit kept free for feedback, in [0, 1) "
                   "(default 0.2 when a controller flies the plan, else 0)")
    p.add_argument("--obstacles", metavar="FILE",
                   help="obstacle file (TOML: [[obstacle]] boxes and half-spaces, "
                   "clearance_m; docs/planner.md); the surface is kept clear by default")
    p.add_argument("--method", choices=("decoupling", "collocation"), default="decoupling",
                   help="decoupling: routes of kinematic motions, written as a mission and "
                   "flown (default); collocation: the least-time trajectory of the full "
                   "dynamics (Radau collocation, CasADi + IPOPT, warm-started from the "
                   "decoupling route), written as DIR/optimum.csv (thrust held on each "
                   "interval) and flown open loop from its thrust table")
    p.add_argument("--segment-duration", type=number(DURATION_S), default=SEGMENT_DURATION_S,
                   metavar="S", help="fixed duration per motion of the comparison plan "
                   f"(default {SEGMENT_DURATION_S:g} s)")
    p.add_argument("--rtol", type=number(RTOL),
                   help=f"relative tolerance of the flown vehicle's integration (default "
                   f"{DEFAULT_RTOL:g} for the continuous proof, --rate 0, {FLIGHT_RTOL:g} at "
                   "a command rate; long open-loop routes may need less)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    add_out_argument(p, DEFAULT_OUT)
    p.add_argument("--json", action="store_true",
                   help="print the plan and the flight's summary as JSON on stdout")
    p.add_argument("--sample-rate", type=number(SAMPLE_RATE_HZ),
                   help="output samples per second of the continuous proof, --rate 0 "
                   f"(default {DEFAULT_SAMPLE_RATE_HZ:g})")
    add_flight_arguments(p)
    add_target_arguments(p)
    p.set_defaults(run=run)


TOTAL_S = Range("s", 0.0, 1e5, open_low=True)
MARGIN = Range("share of each limit", 0.0, 0.99)


def _vehicle_ref(spec: str) -> str:
    path = Path(spec)
    return str(path.resolve()) if path.suffix == ".toml" or path.exists() else spec


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from geoauv.mission import load_mission
    from geoauv.obstacles import SURFACE_ONLY, load_obstacles
    from geoauv.planner import RouteSettings, plan_route
    from geoauv.runner import plan_mission, summary, write_files
    from geoauv.vehicle import Vehicle

    if args.out is None:  # '' is refused by the output folder, not replaced
        args.out = DEFAULT_OUT
    output = OutputFolder(args.out)  # checked now, written only when the run succeeded
    vehicle = Vehicle.load(args.vehicle)
    start = parse_pose(args.start, "--from")
    goal = parse_pose(args.goal, "--to")
    failed = tuple(parse_indices(args.failed_thrusters, "--failed-thrusters",
                                 len(vehicle.thrusters))) if (
        args.failed_thrusters is not None) else ()
    with attributed(f"--failed-thrusters {args.failed_thrusters}"):
        vehicle.without_thrusters(failed)  # at least one thruster left
    target = wants_target(args, {"--objective energy": args.objective == "energy",
                                 f"--profile {args.profile}": args.profile not in (
                                     None, "time-optimal"),
                                 "--method collocation": args.method == "collocation"})
    if args.total_time is not None and args.objective != "energy":
        raise InputError(f"--total-time {args.total_time:g} with --objective "
                         f"{args.objective}: expected --objective energy (the time objective "
                         "flies each motion in its shortest duration)")
    if args.method == "collocation":
        check_collocation(args)
    elif not target:
        check_flight_args(args)
    margin = args.thrust_margin
    if margin is None:  # feedback needs room: 0.2 when a controller flies the plan
        margin = 0.2 if args.rate > 0 and args.control != "open" else 0.0
    obstacles = load_obstacles(args.obstacles) if args.obstacles else SURFACE_ONLY
    def route_at(margin: float) -> PlannedRoute:
        with attributed(f"--from {args.start} --to {args.goal}"):  # an unreachable goal
            return plan_route(vehicle, (start[:3], np.radians(start[3:])),
                              (goal[:3], np.radians(goal[3:])),
                              RouteSettings(failed=failed, objective=args.objective,
                                            total_time=args.total_time,
                                            fixed_duration=args.segment_duration,
                                            vehicle_ref=_vehicle_ref(args.vehicle),
                                            profile=args.profile, margin=margin,
                                            obstacles=obstacles))

    with stages("plan", ("start-up", "planning", "flying", "writing")) as step:
        step("start-up")
        started = kernels.start(kernels.mission_kernels(args.rate))  # once per process
        step("planning")
        routed = route_at(margin)
        if target:
            return route_to_target(args, route_at, routed)
        if args.method == "collocation":
            return _collocation(routed, vehicle.without_thrusters(failed), args, output)
        extra = {"startup_s": started, "planning_s": routed.planning_s, "method": args.method,
                 "profile": routed.profile, "thrust_margin": routed.margin,
                 "shortest_quintic_s": routed.smooth}
        with output as stage:
            (stage / "plan.toml").write_text(routed.mission.to_toml())
            planned = plan_mission(load_mission(stage / "plan.toml"))
            step("flying")
            flight, compare = fly_from_args(args, planned, failed)
            step("writing")
            write_files(flight, stage, figures=not args.no_figures, compare=compare, extra=extra,
                        tolerance=tolerance(args))
    folder, plan_file = output.target, output.target / "plan.toml"
    info = summary(flight, tolerance(args))
    if args.json:
        emit_json({"plan": extra | {"file": str(plan_file), "candidates": routed.candidates,
                                    "total_s": routed.total,
                                    "segment_duration_s": args.segment_duration,
                                    "fixed_duration_total_s": routed.fixed_duration_total,
                                    "segments": [{"name": s.name, "duration_s": s.duration}
                                                 for s in routed.mission.segments]},
                   "flight": info, "folder": str(folder)})
        return 0
    lost = f", without thrusters {','.join(map(str, failed))}" if failed else ""
    print(f"planned {len(routed.mission.segments)} motion(s) for {vehicle.name}{lost} "
          f"({args.objective}, {routed.profile}, thrust margin {routed.margin:g}) in "
          f"{1e3 * routed.planning_s:.0f} ms (after a start-up of {started:.2f} s: numba and its "
          f"cached kernels), best of {routed.candidates} route(s): "
          f"{routed.total:.2f} s (quintic profiles: {sum(routed.smooth):.2f} s; the same route "
          f"at {args.segment_duration:g} s per motion: {routed.fixed_duration_total:g} s)")
    for seg, best, smooth in zip(routed.mission.segments, routed.shortest, routed.smooth,
                                 strict=True):
        print(f"  {seg.name:<32} {seg.duration:7.2f} s (shortest in limits {best:.2f} s; "
              f"quintic {smooth:.2f} s)")
    print(f"  flown: final {np.round(info['final_simulated']['position'], 4).tolist()} m, "
          f"{np.round(info['final_simulated']['euler_deg'], 3).tolist()} deg"
          + (f"; reached the surface at t = {info['end_time_s']:.2f} s and stopped there"
             if flight.surfaced else ""))
    print_flight(info, compare)
    print(f"  wrote {plan_file} (run it again with: geoauv mission run {plan_file}) "
          f"and the mission outputs in {folder}/")
    return 0


def check_collocation(args: argparse.Namespace) -> None:
    """--method collocation solves the least-time optimum and flies its thrust table open
    loop on the model: the flight options, the energy objective and the comparison plan's
    options are refused (one line)."""
    given = given_flight_options(args)
    given += [f"--objective {args.objective}"] if args.objective != "time" else []
    given += [f"--{name.replace('_', '-')} {getattr(args, name):g}"
              for name in ("rtol", "sample_rate", "total_time")
              if getattr(args, name) is not None]
    given += ([f"--segment-duration {args.segment_duration:g}"]
              if args.segment_duration != SEGMENT_DURATION_S else [])
    given += ["--no-figures"] if args.no_figures else []
    if given:
        raise InputError(f"--method collocation with {' '.join(given)}: expected none of them "
                         "(the optimum is the least time, its thrust table flown open loop on "
                         "the model; it writes optimum.csv and summary.json, no figures)")


def _collocation(routed: PlannedRoute, vehicle: Vehicle, args: argparse.Namespace,
                 output: OutputFolder) -> int:
    """--method collocation: solve, write optimum.csv and summary.json, print the comparison."""
    import numpy as np

    from geoauv.collocation import optimum
    from geoauv.simulate import write_table

    began = time.perf_counter()
    best = optimum(vehicle, routed.mission.plan(), routed.margin)
    planning = routed.planning_s + time.perf_counter() - began
    names = ["x", "y", "z", "qw", "qx", "qy", "qz", "nu_1", "nu_2", "nu_3", "omega_1",
             "omega_2", "omega_3"]
    info = {"method": "collocation", "planning_s": planning, "profile": "collocation",
            "thrust_margin": routed.margin, "duration_s": best.duration,
            "decoupling_route_s": routed.total, "ipopt_status": best.solver_status,
            "ipopt_iterations": best.iterations, "open_loop_end_error_m": best.end_error_m,
            "nodes": len(best.t)}
    with output as stage:
        write_table(stage / "optimum.csv", ["t"] + names + [
            f"u_{k}" for k in range(1, best.u.shape[1] + 1)],
            np.column_stack((best.t, best.y, best.u)))
        write_json(stage / "summary.json", info)
    folder = output.target
    if args.json:
        emit_json(info | {"folder": str(folder)})
        return 0
    print(f"collocation optimum for {vehicle.name}: {best.duration:.2f} s (IPOPT: "
          f"{best.solver_status}; the decoupling route: {routed.total:.2f} s) in "
          f"{planning:.1f} s; its thrust table flown open loop ends "
          f"{best.end_error_m:.3g} m from the goal")
    print(f"  wrote {folder / 'optimum.csv'} and {folder / 'summary.json'}")
    return 0
