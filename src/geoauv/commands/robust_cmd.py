"""``geoauv robust``: Monte Carlo robustness of a plan over sampled truth vehicles."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from geoauv.commands.args import (
    add_out_argument,
    default_out,
    emit_json,
    number,
    parse_floats,
    vehicle_ref,
)
from geoauv.commands.flight_args import (
    LATENCY_S,
    NOISE,
    TOLERANCE,
    add_law_arguments,
    lqr_scales,
)
from geoauv.errors import InputError
from geoauv.options import CONTROLS, DEFAULT_CONTROL, DEFAULT_DISTURBANCE_GAIN, FEEDBACKS
from geoauv.output import OutputFolder
from geoauv.ranges import DURATION_S, Range

if TYPE_CHECKING:
    from geoauv.robust import FlightOptions
    from geoauv.robust.cluster import DaskOptions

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
        "values an identified vehicle file carries, flies the plan on each (closed loop "
        "under --control, default lqr, or open loop with --control open), and writes "
        "DIR/samples.csv (a row per sample: "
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
    p.add_argument("--control", choices=CONTROLS, default=DEFAULT_CONTROL,
                   help="open: the plan's thrusts played back; lqr/pd: closed loop (default "
                   f"{DEFAULT_CONTROL})")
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
    add_law_arguments(p.add_argument_group("every sample's sensing, commands and law "
                                           "(as mission run's; docs/control.md)"))
    p.add_argument("--paths", type=number(PATHS), default=40, metavar="M",
                   help="flown paths drawn in tube.png (default 40; 0: no figures)")
    p.add_argument("--json", action="store_true", help="print summary.json")
    add_out_argument(p, "runs/robust-<mission name>")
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
    add_dask_arguments(parser)


def add_dask_arguments(p: argparse.ArgumentParser) -> None:
    """--dask and how to reach the cluster (geoauv.robust.cluster; docs/robust.md)."""
    p.add_argument("--dask", metavar="ADDRESS|local",
                   help="run on a Dask cluster: 'local' for a LocalCluster of --workers "
                   "processes, or a scheduler tls://HOST:8786 (with --dask-ca, --dask-cert); "
                   "tcp:// only on this machine unless --dask-insecure. A cluster runs "
                   "pickled code: use only clusters you trust")
    p.add_argument("--dask-timeout", type=number(DURATION_S), default=10.0, metavar="S",
                   help="give up connecting to the scheduler after S seconds (default 10)")
    p.add_argument("--dask-wait-workers", type=number(DURATION_S), default=60.0, metavar="S",
                   help="give up when no worker has joined after S seconds (default 60)")
    p.add_argument("--dask-ca", metavar="PEM", help="the cluster's certificate authority (tls://)")
    p.add_argument("--dask-cert", metavar="PEM",
                   help="this client's certificate (tls://; may hold the key too)")
    p.add_argument("--dask-key", metavar="PEM", help="this client's private key (tls://)")
    p.add_argument("--dask-insecure", action="store_true",
                   help="allow a plain tcp:// scheduler on another machine (unencrypted, "
                   "unauthenticated: anyone on the network can run code through it)")


def dask_options(args: argparse.Namespace) -> DaskOptions | None:
    """The --dask* options, checked (one line before any work), or None without --dask."""
    from geoauv.robust.cluster import DaskOptions

    if args.dask is None:
        for name in ("dask_ca", "dask_cert", "dask_key"):
            if getattr(args, name):
                raise InputError(f"--{name.replace('_', '-')} without --dask: expected "
                                 "--dask tls://HOST:PORT")
        return None
    options = DaskOptions(args.dask, args.dask_timeout, args.dask_wait_workers, args.dask_ca,
                          args.dask_cert, args.dask_key, args.dask_insecure)
    options.check()
    return options


def flight_options(args: argparse.Namespace) -> FlightOptions:
    """How every sample is flown (``robust`` and ``--robust``): --control ... --learn-inertia,
    checked as one flight's settings (one line, before any sample is drawn)."""
    from geoauv.robust import FlightOptions
    from geoauv.robust.flights import flight_settings

    pos, att = parse_floats(args.tolerance, 2, "--tolerance", TOLERANCE)
    noise = parse_floats(args.noise, 2, "--noise", NOISE) if args.noise else (0.0, 0.0)
    gain = DEFAULT_DISTURBANCE_GAIN if args.disturbance_gain is None else args.disturbance_gain
    options = FlightOptions(args.control, args.feedback, args.rate, args.latency, (pos, att),
                            jitter_s=args.jitter, noise=(noise[0], noise[1]), imu=args.imu,
                            quantize=args.quantize, predict=args.predict,
                            weights=lqr_scales(args), disturbance_gain=gain,
                            learn_inertia=args.learn_inertia)
    flight_settings(options)
    return options


def run(args: argparse.Namespace) -> int:
    if args.feedback == "onboard" and args.control == "open":
        raise InputError(f"--feedback onboard with --control {args.control}: expected "
                         "--control lqr or pd (open loop uses no feedback)")
    from geoauv.robust import Job, run_robust
    from geoauv.robust.uncertainty import load_uncertainty, uncertainty_of_vehicle

    if args.out is None:  # '' is refused by the output folder, not replaced
        args.out = default_out(args.mission, "robust-")
    out = OutputFolder(args.out)  # checked now, written only when the run succeeded
    dask = dask_options(args)
    options = flight_options(args)
    truth = args.truth
    if args.uncertainty:
        uncertainty = load_uncertainty(args.uncertainty)
    else:
        uncertainty = uncertainty_of_vehicle(args.from_identified)
        truth = truth or args.from_identified
    job = Job(args.mission, args.vehicle, truth, uncertainty, options, args.seed)
    data = run_robust(job, args.samples, out, args.workers, dask, args.paths)
    if args.json:
        emit_json(data)
    else:
        print(f"{data['samples']} flights of {data['mission']}: success rate "
              f"{data['success_rate']:.1%}; final position error p50/p95/p99 "
              f"{data['final_position_m']['p50']:.3g}/{data['final_position_m']['p95']:.3g}/"
              f"{data['final_position_m']['p99']:.3g} m; worst sample {data['worst']['index']}"
              f" -> {out.target}")
        worst = data["worst"]
        if worst.get("vehicle_file_refused"):
            why = f"sample {worst['index']} has {worst['vehicle_file_why']}, so " \
                if worst.get("vehicle_file_why") else ""
            print(f"  no worst_vehicle.toml: {why}the worst sample is not a vehicle file "
                  f"geoauv reads ({worst['vehicle_file_refused']})")
    return 0
