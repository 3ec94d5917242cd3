"""``geoauv mission list | check | run``: plan, check and fly missions in simulation."""

from __future__ import annotations

import argparse
import time

from geoauv import kernels
from geoauv.commands.args import (
    add_out_argument,
    add_vehicle_override,
    default_out,
    emit_json,
    number,
)
from geoauv.commands.flight_args import (
    DEFAULT_SAMPLE_RATE_HZ,
    add_flight_arguments,
    check_flight_args,
    fly_from_args,
    print_flight,
    tolerance,
)
from geoauv.commands.target_args import add_target_arguments, mission_to_target, wants_target
from geoauv.options import DEFAULT_RTOL, FLIGHT_RTOL
from geoauv.output import OutputFolder
from geoauv.progress import stages
from geoauv.ranges import RTOL, SAMPLE_RATE_HZ


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("mission", help="plan, check and simulate missions",
                       description="Missions: a start pose and concatenated kinematic motions "
                       "(decoupling fields flown rest to rest). Format: docs/missions.md.")
    msub = p.add_subparsers(dest="mission_command", required=True, metavar="ACTION")
    lst = msub.add_parser("list", help="list the built-in missions and where their files are",
                          description="List the built-in missions (the thesis's three): "
                          "segments, duration, description and the file each is read from.")
    lst.add_argument("--json", action="store_true", help="print JSON")
    lst.set_defaults(run=run_list)
    check = msub.add_parser(
        "check", help="validate a mission and check it can be flown, without simulating",
        description="Validate a mission file, check that every segment is a decoupling field "
        "of the vehicle's thrusters, realizable against gravity and buoyancy (eq. 3.5) along "
        "the whole motion, and inside the thrust limits; print each segment's peak thrust and "
        "the shortest duration its thrust limits allow. Exit code 2 on the first problem.")
    check.add_argument("mission", metavar="NAME|FILE")
    add_vehicle_override(check)
    check.add_argument("--json", action="store_true", help="print JSON")
    check.set_defaults(run=run_check)
    run = msub.add_parser(
        "run", help="plan, allocate and fly a mission in simulation; write results and figures",
        description="Plan the mission on its vehicle (the model), then fly it: at --rate Hz "
        "(zero-order hold) under --control (default lqr, closed loop) on the --truth vehicle "
        "(default: the model), and compare with the plan. --rate 0 --control open is the "
        "continuous proof that plan and model agree. Writes DIR/summary.json (with "
        "final_error, max_tracking_error, saturated_fraction and flight: 'within tolerance' "
        "or 'off the plan'), controls.csv (one row per command step: t, sigma_1..6, u_1..n "
        "held on [t, t + 1/rate), feedforward_1..n, delivered_1..n: what the flown vehicle "
        "made), motor_commands.csv (NXT power), "
        "trajectory.csv (plan_* and sim_* pose and body velocity at the step times and the "
        "end) and figures thrust.png, velocity_position.png, pose.png, tracking.png, "
        "path3d.png, and for a command-rate flight flown.png, tracking_error.png, "
        "thrust_split.png. Nothing is written when the plan cannot be flown.",
        epilog="example: geoauv mission run mission3 --truth lauv-as-built --compare-open "
        "--out runs/mission3")
    run.add_argument("mission", metavar="NAME|FILE", help="built-in mission or mission file")
    add_out_argument(run, "runs/<mission name>")
    run.add_argument("--json", action="store_true",
                     help="print the summary (summary.json's content) as JSON on stdout")
    add_vehicle_override(run)
    run.add_argument("--rtol", type=number(RTOL),
                     help=f"relative tolerance of the flown vehicle's integration (default "
                     f"{DEFAULT_RTOL:g} for the continuous proof, --rate 0, "
                     f"{FLIGHT_RTOL:g} at a command rate; {RTOL.expected()})")
    run.add_argument("--sample-rate", type=number(SAMPLE_RATE_HZ),
                     help=f"output samples per second of the continuous proof, --rate 0 "
                     f"(default {DEFAULT_SAMPLE_RATE_HZ:g}; {SAMPLE_RATE_HZ.expected()})")
    run.add_argument("--no-figures", action="store_true", help="skip the figures")
    add_flight_arguments(run)
    add_target_arguments(run)
    run.set_defaults(run=run_run)
    from geoauv.commands.station_cmd import add_fly_parser

    add_fly_parser(msub)


def run_list(args: argparse.Namespace) -> int:
    from geoauv.mission import builtin_missions, load_mission

    rows = []
    for name in builtin_missions():
        mission = load_mission(name)
        rows.append({"name": name, "segments": len(mission.segments),
                     "duration_s": mission.duration,
                     "description": mission.description, "vehicle": mission.vehicle,
                     "file": mission.path})
    if args.json:
        emit_json({"missions": rows})
        return 0
    for r in rows:
        print(f"{r['name']:<10} {r['segments']} segment(s), {r['duration_s']:g} s: "
              f"{r['description']}\n{'':<10} {r['file']}")
    return 0


def run_check(args: argparse.Namespace) -> int:
    from geoauv.runner import plan_mission_ref

    with stages("mission check", ("planning", "shortest durations")) as stage:
        stage("planning")
        planned = plan_mission_ref(args.mission, args.vehicle)
        rows = _check_rows(planned, stage)
    if args.json:
        emit_json({"mission": planned.mission.name, "vehicle": planned.vehicle.name,
                   "feasible": True, "segments": rows})
        return 0
    obstacles = planned.mission.obstacles
    print(f"{planned.mission.name} on {planned.vehicle.name}: feasible "
          f"(every field decoupling, realizable, within the thrust limits; clear of "
          f"{', '.join(o.name for o in obstacles.items) or 'no obstacles'}"
          + (f" (required clearance {obstacles.clearance:g} m)" if obstacles.clearance else "")
          + ")")
    for r in rows:
        best = r["shortest_duration_s"]
        shortest = "(a hold: any)" if best is None else f"{best:.2f} s"
        print(f"  {r['segment']}. {r['name']:<24} {r['duration_s']:7.2f} s  peak thrust "
              f"{r['peak_thrust_N']:.3f} N  margin left {100 * r['thrust_margin_left']:.1f} % "
              f"of the limits  shortest in limits {shortest}")
    return 0


def _check_rows(planned, stage) -> list[dict]:
    """Per segment: duration, peak thrust, thrust margin left, the shortest duration within
    the thrust limits (``stage`` told how many segments are done)."""
    from geoauv.feasibility import margin_left, shortest_duration

    rows = []
    margins = margin_left(planned.vehicle, planned.plan)
    count = len(planned.plan.motions)
    for k, (motion, report, margin) in enumerate(zip(planned.plan.motions, planned.reports,
                                                     margins, strict=True)):
        stage("shortest durations", f"{k} of {count} segments")
        best = shortest_duration(planned.vehicle, motion)
        rows.append({"segment": report.index + 1, "name": motion.name,
                     "duration_s": motion.duration,
                     "peak_thrust_N": float(report.peak_thrust.max()),
                     "thrust_margin_left": margin,
                     "shortest_duration_s": best, "realizable": report.realizable,
                     "saturated": report.saturated})
    return rows


def run_run(args: argparse.Namespace) -> int:
    import numpy as np

    from geoauv.runner import plan_mission_ref, summary, write_outputs

    if args.out is None:  # '' is refused by the output folder, not replaced
        args.out = default_out(args.mission)
    OutputFolder(args.out)  # a bad --out is refused before the work
    if wants_target(args, {}):
        return mission_to_target(args)
    check_flight_args(args)
    with stages("mission run", ("start-up", "planning", "flying", "writing")) as step:
        step("start-up")
        started = kernels.start(kernels.mission_kernels(args.rate))  # once per process
        step("planning")
        clock = time.perf_counter()
        planned = plan_mission_ref(args.mission, args.vehicle)
        planned_at = time.perf_counter()
        step("flying")
        flight, compare = fly_from_args(args, planned, planned.mission.failed_thrusters,
                                        planned.mission.control_weights)
        flown_at = time.perf_counter()
        step("writing")
        written = write_outputs(flight, args.out, figures=not args.no_figures, compare=compare,
                                tolerance=tolerance(args))
    info = summary(flight, tolerance(args))
    if args.json:
        emit_json(info | {"startup_s": started, "planning_s": planned_at - clock,
                          "flight_s": flown_at - planned_at,
                          "folder": str(args.out), "written": [str(p) for p in written]})
        return 0
    low = min(lo for lo, _ in info["thrust_limits_N"])
    high = max(hi for _, hi in info["thrust_limits_N"])
    print(f"{info['mission']} on {info['vehicle']}: feasible, {info['duration_s']:g} s, "
          f"{len(info['segments'])} segment(s); peak thrust {max(info['peak_thrust_N']):.3f} N "
          f"(limits {low:g}..{high:g} N)")
    print(f"  start-up {started:.2f} s (numba and its cached kernels, once per process), "
          f"planned in {planned_at - clock:.2f} s, flown in {flown_at - planned_at:.2f} s")
    final = info["final_simulated"]
    print(f"  final position {np.round(final['position'], 4).tolist()} m, attitude "
          f"{np.round(final['euler_deg'], 3).tolist()} deg")
    if flight.surfaced:
        print(f"  the simulated vehicle reached the surface at t = {info['end_time_s']:.2f} s "
              "and the run stopped there (the model has no free surface)")
    print_flight(info, compare)
    figures = [p.name for p in written if p.suffix == ".png"]
    print(f"  wrote {args.out}/: " + ", ".join(p.name for p in written if p.suffix != ".png")
          + (f"; figures: {', '.join(figures)}" if figures else ""))
    return 0

