"""``geoauv robust``: Monte Carlo robustness of a plan over sampled truth vehicles."""

from __future__ import annotations

import argparse

from geoauv.commands.args import emit_json, number, parse_floats, vehicle_ref
from geoauv.commands.flight_args import LATENCY_S, NOISE, TOLERANCE
from geoauv.control.flight import CONTROLS, FEEDBACKS
from geoauv.errors import InputError
from geoauv.output import OutputFolder
from geoauv.ranges import Range
from geoauv.robust import FlightOptions, Job, run_robust
from geoauv.robust.uncertainty import Uncertainty, load_uncertainty, uncertainty_of_vehicle

SAMPLES = Range("flights", 1.0, 1e6, whole=True)
RATE_HZ = Range("Hz", 0.0, 1000.0, open_low=True)
SEED = Range("seed", 0.0, 2.0**63 - 1, whole=True)
WORKERS = Range("processes", 1.0, 1024.0, whole=True)
PATHS = Range("paths", 0.0, 10000.0, whole=True)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "robust", help="fly a plan on N sampled truth vehicles: success rate, error spread",
        description="Monte Carlo robustness of a plan. Draws N truth vehicles from an "
        "uncertainty file (a normal or uniform distribution per parameter: metric entries, "
        "drags, weight and buoyancy, centres of gravity and buoyancy, thruster efficiency "
        "and limits, sensor noise and bias, feedback noise, command latency and jitter; "
        "docs/robust.md) or from the 1-sigma "
        "values an identified vehicle file carries, flies the plan on each (open loop, or "
        "closed loop with --control lqr|pd), and writes DIR/samples.csv (a row per sample: "
        "parameters and outcomes), DIR/summary.json (success rate, p50/p95/p99 of the final "
        "and maximum position and attitude errors, saturated fraction, the worst sample, "
        "parameter importance), DIR/tube.png, DIR/errors.png, DIR/importance.png and "
        "DIR/worst_vehicle.toml (the worst sample; `mission run --truth` flies it again). "
        "The same --seed gives the same samples.csv on any number of workers or scheduler.",
        epilog="example: geoauv robust mission3 --samples 1000 --control lqr --feedback truth "
        "--uncertainty vehicles/lauv-uncertainty.toml --workers 2 --out runs/robust3")
    p.add_argument("mission", metavar="MISSION|PLAN.toml",
                   help="built-in mission or mission/plan file (as `mission run` takes)")
    add_sampling_arguments(p)
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--uncertainty", metavar="FILE", help="uncertainty file (TOML)")
    source.add_argument("--from-identified", type=vehicle_ref, metavar="VEHICLE.toml",
                        help="an identified vehicle file: its [uncertainty] 1-sigma values, "
                        "sampled around it (it is also the nominal truth unless --truth)")
    p.add_argument("--vehicle", type=vehicle_ref, metavar="NAME|FILE",
                   help="plan with this vehicle instead of the mission's")
    p.add_argument("--truth", type=vehicle_ref, metavar="NAME|FILE",
                   help="nominal truth the samples are drawn around (default: the planning "
                   "vehicle)")
    p.add_argument("--control", choices=CONTROLS, default="open",
                   help="open: the plan's thrusts played back; lqr/pd: closed loop (default "
                   "open)")
    p.add_argument("--feedback", choices=FEEDBACKS, default="truth",
                   help="closed loop: true state or onboard sensors (default truth)")
    p.add_argument("--rate", type=number(RATE_HZ), default=20.0, metavar="HZ",
                   help="closed-loop command rate (default 20)")
    p.add_argument("--latency", type=number(LATENCY_S), default=0.0, metavar="S",
                   help="nominal command latency in s (default 0; the file can spread it)")
    p.add_argument("--jitter", type=number(LATENCY_S), default=0.0, metavar="S",
                   help="nominal largest extra delay of a command within its step in s "
                   "(default 0; the file can spread it)")
    p.add_argument("--noise", metavar="POS_M,ATT_DEG", default="0,0",
                   help="nominal standard deviations of the truth feedback (default 0,0; the "
                   "file can spread them)")
    p.add_argument("--tolerance", default="0.05,2", metavar="POS_M,ATT_DEG",
                   help="final pose error that counts as a success (default 0.05 m, 2 deg)")
    p.add_argument("--paths", type=number(PATHS), default=40, metavar="M",
                   help="flown paths drawn in tube.png (default 40; 0: no figures)")
    p.add_argument("--json", action="store_true", help="print summary.json")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.set_defaults(run=run)


def add_sampling_arguments(parser, samples: int | None = None, seed: bool = True) -> None:
    """--samples N (required unless a default ``samples`` is given), --seed (unless the
    command has its own), --workers K and --dask ADDRESS|local: how the samples are drawn
    and flown (also `plan`/`mission run --robust`)."""
    parser.add_argument("--samples", type=number(SAMPLES), required=samples is None,
                        default=samples, metavar="N",
                        help="number of truths" + (f" (at most, per candidate; default "
                                                   f"{samples})" if samples else ""))
    if seed:
        parser.add_argument("--seed", type=number(SEED), default=0,
                            help="seed of the samples (default 0)")
    parser.add_argument("--workers", type=number(WORKERS), default=1, metavar="K",
                        help="local worker processes, or LocalCluster workers (default 1)")
    parser.add_argument("--dask", metavar="ADDRESS|local",
                        help="run on a Dask cluster: a scheduler address (tcp://host:8786) "
                        "or 'local' for a LocalCluster of --workers processes")


def run(args: argparse.Namespace) -> int:
    if args.feedback == "onboard" and args.control == "open":
        raise InputError(f"--feedback onboard with --control {args.control}: expected "
                         "--control lqr or pd (open loop uses no feedback)")
    out = OutputFolder(args.out)  # checked now, written only when the run succeeded
    pos, att = parse_floats(args.tolerance, 2, "--tolerance", TOLERANCE)
    uncertainty: Uncertainty
    truth = args.truth
    if args.uncertainty:
        uncertainty = load_uncertainty(args.uncertainty)
    else:
        uncertainty = uncertainty_of_vehicle(args.from_identified)
        truth = truth or args.from_identified
    noise = parse_floats(args.noise, 2, "--noise", NOISE)
    options = FlightOptions(args.control, args.feedback, args.rate, args.latency, (pos, att),
                            jitter_s=args.jitter, noise=(noise[0], noise[1]))
    job = Job(args.mission, args.vehicle, truth, uncertainty, options, args.seed)
    data = run_robust(job, args.samples, out, args.workers, args.dask, args.paths)
    if args.json:
        emit_json(data)
    else:
        print(f"{data['samples']} flights of {data['mission']}: success rate "
              f"{data['success_rate']:.1%}; final position error p50/p95/p99 "
              f"{data['final_position_m']['p50']:.3g}/{data['final_position_m']['p95']:.3g}/"
              f"{data['final_position_m']['p99']:.3g} m; worst sample {data['worst']['index']}"
              f" -> {out.target}")
    return 0
