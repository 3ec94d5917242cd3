"""Flight options shared by ``mission run`` and ``plan``: the truth vehicle, the command rate,
the controller and its feedback (docs/control.md)."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from geoauv.commands.args import number, parse_floats, vehicle_ref
from geoauv.errors import InputError, attributed
from geoauv.options import (
    CONTROLS,
    DEFAULT_CONTROL,
    DEFAULT_DISTURBANCE_GAIN,
    DEFAULT_LQR_SCALES,
    DEFAULT_RTOL,
    FEEDBACKS,
    IMUS,
    random_flight,
)
from geoauv.ranges import Range

if TYPE_CHECKING:  # the flight modules are imported when a flight is flown, not for --help
    from geoauv.control.flight import FlightSettings
    from geoauv.control.lqr import Weights
    from geoauv.runner import Flight
    from geoauv.vehicle import Vehicle

RATE_HZ = Range("Hz, 0 = the continuous proof", 0.0, 1000.0)
LATENCY_S = Range("s", 0.0, 10.0)
SEED = Range("seed", 0.0, 2.0**32 - 1, whole=True)
NOISE = Range("m and deg, standard deviations", 0.0, 1e3)
TOLERANCE = Range("m and deg", 0.0, 1e4, open_low=True)
DEFAULT_SAMPLE_RATE_HZ = 10.0  # samples per second of the continuous proof
DISTURBANCE_GAIN = Range("share per step", 0.0, 1.0)
LQR_SCALE = Range("Bryson scales, the tolerated error per axis", 0.0, 1e6)  # 0: see Weights


def add_flight_arguments(parser: argparse.ArgumentParser) -> None:
    """--truth, --rate, --control, --feedback, --quantize, --latency, --tolerance, ..."""
    g = parser.add_argument_group("flight (docs/control.md)")
    g.add_argument("--truth", type=vehicle_ref, metavar="NAME|FILE",
                   help="fly this vehicle while the plan uses the model (e.g. the as-built "
                   "'lauv-as-built'); the plan's failed thrusters apply to it too")
    g.add_argument("--rate", type=number(RATE_HZ), default=20.0, metavar="HZ",
                   help="command rate, zero-order hold (default 20; 0: the continuous proof "
                   "that plan and model agree, open loop only)")
    g.add_argument("--control", choices=CONTROLS, default=DEFAULT_CONTROL,
                   help="open: the plan's feedforward alone; lqr: time-varying LQR along the "
                   "plan; pd: geometric PD on attitude, depth and surge (default lqr)")
    g.add_argument("--feedback", choices=FEEDBACKS, default="truth",
                   help="truth: the flown state (with --noise); onboard: gyro, accelerometer "
                   "tilt and pressure depth through the estimator, horizontal position open "
                   "loop (default truth)")
    g.add_argument("--noise", metavar="POS_M,ATT_DEG", default=None,
                   help="standard deviations of the truth feedback (default 0,0)")
    g.add_argument("--latency", type=number(LATENCY_S), default=0.0, metavar="S",
                   help="age of the measurement a command is computed from (default 0)")
    g.add_argument("--jitter", type=number(LATENCY_S), default=0.0, metavar="S",
                   help="largest random extra delay of a command within its step (uniform "
                   "per step, drawn from --seed; the previous thrust is held until it "
                   "arrives; default 0)")
    g.add_argument("--tolerance", default="0.05,2", metavar="POS_M,ATT_DEG",
                   help="final error within which the flight is on the plan (default 0.05,2)")
    add_law_arguments(g)
    g.add_argument("--identified", type=vehicle_ref, metavar="NAME|FILE",
                   help="LQR on onboard feedback: the vehicle an identification found "
                   "(`geoauv identify vehicle`'s file): the Kalman filter predicts with it and "
                   "the disturbance observer keeps its responsiveness on the axes the gyro "
                   "does not measure (the plan and gains stay the model's; docs/control.md, "
                   "'Latency')")
    g.add_argument("--margin-gains", action="store_true",
                   help="LQR: soften the attitude and rate scales of its weights (x1 to x4) "
                   "to the stiffest whose delay margin covers --latency and --jitter, chosen "
                   "before the flight and printed (docs/control.md, 'Latency')")
    g.add_argument("--beyond-margin", action="store_true",
                   help="fly an LQR latency beyond the plan's delay margin (one warning line "
                   "instead of the refusal; robust's reproduce lines use it: its samples are "
                   "flown wherever they fall)")
    g.add_argument("--compare-open", action="store_true",
                   help="also fly the feedforward alone and draw it beside the flight")
    g.add_argument("--seed", type=number(SEED), default=0, help="noise seed (default 0)")
    parser.set_defaults(flight_defaults={a.dest: (max(a.option_strings, key=len), a.default)
                                         for a in g._group_actions})


def given_flight_options(args: argparse.Namespace) -> list[str]:
    """The flight options given a value other than their default, as typed (``--rate 0``,
    ``--quantize``): what a command that flies nothing refuses."""
    given = []
    for dest, (option, default) in args.flight_defaults.items():
        value = getattr(args, dest)
        if value != default:
            given.append(option if value is True else f"{option} {value:g}"
                         if isinstance(value, float) else f"{option} {value}")
    return given


def add_law_arguments(g: argparse._ArgumentGroup) -> None:
    """--imu, --quantize, --disturbance-gain, --predict and :func:`add_learning_arguments`:
    how every flight is sensed, sent and controlled (``mission run``, ``plan`` and
    ``robust``)."""
    g.add_argument("--imu", choices=IMUS, default="gyro1",
                   help="onboard rate sensor: gyro1 (the HiTechnic gyro, yaw rate only, as in "
                   "the thesis) or imu3 (three-axis) (default gyro1)")
    g.add_argument("--quantize", action="store_true",
                   help="send whole NXT powers through each motor's thrust curve (dead band, "
                   "error diffusion)")
    g.add_argument("--disturbance-gain", type=number(DISTURBANCE_GAIN), default=None,
                   metavar="BETA",
                   help="LQR's disturbance observer: each step the estimate of the "
                   "acceleration the model lacks moves this share toward what the last step "
                   "showed, and the force that cancels it is added (0: off; default "
                   f"{DEFAULT_DISTURBANCE_GAIN:g}; docs/control.md)")
    g.add_argument("--predict", action="store_true",
                   help="LQR: act on the error predicted over the latency by the disturbance "
                   "observer's learnt model (docs/control.md, 'Latency')")
    add_learning_arguments(g)


def add_learning_arguments(g: argparse._ArgumentGroup | argparse.ArgumentParser) -> None:
    """--lqr-scales and --learn-inertia: LQR's weights and what its Kalman filter learns
    (``mission run``, ``plan``, ``robust`` and ``mission fly``)."""
    g.add_argument("--lqr-scales", metavar="POS_M,ATT_DEG,VEL_M_S,RATE_DEG_S,THRUST_N,TERMINAL",
                   help="LQR weights as Bryson scales (tolerated error per axis; default from "
                   "the mission file's [control] table, else "
                   + ",".join(f"{v:g}" for v in DEFAULT_LQR_SCALES) + ")")
    g.add_argument("--learn-inertia", action="store_true",
                   help="LQR on onboard feedback with the one-axis gyro, no --identified: the "
                   "Kalman filter learns the roll and pitch responsiveness (the model's inertia "
                   "over the vehicle's) and drag shares from the tilt, written to summary.json "
                   "(learnt.filter; docs/control.md, 'Latency')")


def flight_settings(args: argparse.Namespace, weights: Weights | None = None) -> FlightSettings:
    """FlightSettings from the options; ``weights`` (e.g. a mission file's) unless
    --lqr-scales is given."""
    from geoauv.control.flight import FlightSettings
    from geoauv.control.lqr import Weights
    from geoauv.sensing.onboard import sensor_errors
    from geoauv.vehicle import Vehicle

    weights = lqr_scales(args) or weights
    noise = parse_floats(args.noise, 2, "--noise", NOISE) if args.noise else (0.0, 0.0)
    rtol = {"rtol": args.rtol} if getattr(args, "rtol", None) is not None else {}
    return FlightSettings(control=args.control, feedback=args.feedback, rate_hz=args.rate,
                          **rtol,
                          quantize=args.quantize, latency_s=args.latency,
                          tolerance=tolerance(args), weights=weights or Weights(),
                          seed=args.seed, noise=tuple(noise), imu=args.imu,
                          jitter_s=args.jitter, sensors=sensor_errors(args.truth),
                          predict=args.predict, margin_gains=args.margin_gains,
                          learn_inertia=args.learn_inertia,
                          identified=Vehicle.load(args.identified) if args.identified else None,
                          disturbance_gain=DEFAULT_DISTURBANCE_GAIN
                          if args.disturbance_gain is None
                          else args.disturbance_gain)


def lqr_scales(args: argparse.Namespace) -> Weights | None:
    """The LQR weights --lqr-scales gives (None without it)."""
    from geoauv.control.lqr import Weights

    if not args.lqr_scales:
        return None
    scales = parse_floats(args.lqr_scales, len(Weights.FIELDS), "--lqr-scales", LQR_SCALE)
    with attributed(f"--lqr-scales {args.lqr_scales}"):  # a scale Weights refuses (0 thrust)
        return Weights(*scales)


def check_flight_args(args: argparse.Namespace) -> None:
    """The flight options of ``mission run`` and ``plan`` checked together, before any work:
    each given one is used by the flight asked for, or refused in one line (at a command
    rate, also by FlightSettings' own checks: --learn-inertia, --identified, --predict and
    --margin-gains where the flight cannot use them; they came after the planning)."""
    check_continuous(args)
    check_applies(args)
    check_sample_rate(args)
    tolerance(args)
    if args.rate:
        flight_settings(args)


def tolerance(args: argparse.Namespace) -> tuple[float, float]:
    """--tolerance POS_M,ATT_DEG: the final error within which the flight is on the plan
    (also the continuous proof's)."""
    pos, att = parse_floats(args.tolerance, 2, "--tolerance", TOLERANCE)
    return pos, att


def check_continuous(args: argparse.Namespace) -> None:
    """--rate 0 is the continuous open-loop proof: no controller, sensors or quantisation."""
    if args.rate != 0:
        return
    given = [f"--control {args.control}" if args.control != "open" else "",
             f"--feedback {args.feedback}" if args.feedback != "truth" else "",
             "--quantize" if args.quantize else "",
             f"--latency {args.latency:g}" if args.latency else "",
             f"--jitter {args.jitter:g}" if args.jitter else "",
             f"--noise {args.noise}" if args.noise else "",
             f"--disturbance-gain {args.disturbance_gain:g}"
             if args.disturbance_gain is not None else "",
             "--predict" if args.predict else "",
             f"--identified {args.identified}" if args.identified else "",
             "--margin-gains" if args.margin_gains else "",
             "--learn-inertia" if args.learn_inertia else "",
             "--compare-open" if args.compare_open else ""]
    given = [g for g in given if g]
    if given:
        raise InputError(f"--rate 0 with {' '.join(given)}: expected --control open and no "
                         "--feedback/--quantize/--latency/--jitter/--noise/--disturbance-gain/"
                         "--predict/--identified/--margin-gains/--learn-inertia/--compare-open "
                         "(--rate 0 is the continuous proof: the feedforward alone)")


def check_applies(args: argparse.Namespace, one_flight: bool = True) -> None:
    """Each option reaches the flight or is refused in one line: what --control open, pd
    and the truth feedback do not use. ``one_flight``: the options are one flight's
    (mission run, plan), not the nominal values of samples an uncertainty file spreads
    (robust, --robust): also :func:`_check_one_flight`."""
    if args.control == "open" and args.feedback == "onboard":
        raise InputError("--feedback onboard with --control open: expected --control lqr or "
                         "pd (open loop uses no feedback)")
    noise = parse_floats(args.noise, 2, "--noise", NOISE) if args.noise else (0.0, 0.0)
    noisy = f"--noise {args.noise}" if any(noise) else ""
    law = [f"--lqr-scales {args.lqr_scales}" if args.lqr_scales else "",
           f"--disturbance-gain {args.disturbance_gain:g}"
           if args.disturbance_gain is not None else ""]
    if args.control == "open":
        _refuse("--control open", [f"--latency {args.latency:g}" if args.latency else "",
                                   noisy, *law],
                "expected --control lqr or pd (the open loop plays the plan's thrusts back: "
                "it reads no measurement, so none is late or noisy, and has no gains)")
        if getattr(args, "compare_open", False):
            raise InputError("--compare-open with --control open: expected --control lqr or "
                             "pd (the flight is the open loop already)")
    if args.control == "pd":
        _refuse("--control pd", law, "expected --control lqr (LQR's weights and "
                "disturbance observer; PD has its own gains)")
    if args.feedback == "truth" and args.imu != "gyro1":
        raise InputError(f"--imu {args.imu} with --feedback truth: expected --feedback "
                         "onboard (the rate sensor is onboard; the truth feedback reads the "
                         "flown state)")
    if args.feedback == "onboard" and noisy:
        raise InputError(f"{noisy} with --feedback onboard: expected --feedback truth "
                         "(--noise is the truth feedback's; the onboard sensors' noise is the "
                         "flown vehicle's [sensors] table)")
    if one_flight:
        _check_one_flight(args, noise)


def _check_one_flight(args: argparse.Namespace, noise: tuple[float, float]) -> None:
    """What needs a delay or something random, when the latency, jitter and noise are the
    flight's own (an uncertainty file may spread robust's)."""
    if args.predict and not args.latency:
        raise InputError("--predict without --latency: expected --latency S > 0 (the "
                         "predictor acts over the latency; without one it changes nothing)")
    if args.margin_gains and not (args.latency or args.jitter):
        raise InputError("--margin-gains without --latency or --jitter: expected a delay to "
                         "cover (without one the stiffest scales, those given, are chosen: "
                         "it changes nothing)")
    if args.beyond_margin and not (args.control == "lqr" and args.latency):
        raise InputError("--beyond-margin without an LQR latency: expected --control lqr "
                         "with --latency S > 0 (only an LQR latency beyond the plan's delay "
                         "margin is refused; there is nothing to fly beyond)")
    if args.seed and not random_flight(args.control, args.feedback, args.jitter, noise):
        raise InputError(f"--seed {args.seed} with nothing random: expected --jitter, --noise "
                         "or --feedback onboard (the seed draws the commands' delays, the "
                         "truth feedback's noise and the onboard sensors' noise)")


def _refuse(setting: str, given: list[str], expected: str) -> None:
    """One line naming the options ``given`` (empty strings: not given) that ``setting``
    does not use."""
    given = [g for g in given if g]
    if given:
        raise InputError(f"{setting} with {' '.join(given)}: {expected}")


def check_sample_rate(args: argparse.Namespace) -> float:
    """--sample-rate (default 10) samples the continuous proof alone: refused at a command
    rate, whose flight is sampled at its command steps."""
    if args.sample_rate is not None and args.rate != 0:
        raise InputError(f"--sample-rate {args.sample_rate:g} with --rate {args.rate:g}: "
                         "expected --rate 0 (a command-rate flight is sampled at its command "
                         "steps)")
    return DEFAULT_SAMPLE_RATE_HZ if args.sample_rate is None else args.sample_rate


def truth_vehicle(ref: str | None, failed: tuple[int, ...]) -> Vehicle | None:
    """The --truth vehicle with the plan's failed thrusters removed (None without --truth)."""
    if not ref:
        return None
    from geoauv.vehicle import Vehicle

    truth = Vehicle.load(ref)
    return truth.without_thrusters(failed) if failed else truth


def fly_from_args(args: argparse.Namespace, planned, failed: tuple[int, ...],
                  weights=None) -> tuple[Flight, Flight | None]:
    """The flight the options ask for, and the open-loop one with --compare-open."""
    from geoauv.runner import fly, fly_at_rate

    truth = truth_vehicle(args.truth, failed)
    if args.rate == 0:
        rtol = DEFAULT_RTOL if args.rtol is None else args.rtol
        return fly(planned, rtol=rtol, sample_rate=check_sample_rate(args), truth=truth), None
    settings = flight_settings(args, weights)
    tracker = None
    if settings.control == "lqr" and settings.latency_s > 0:  # before the flight, not after
        from geoauv.control.flight import checked_tracker

        tracker = checked_tracker(planned, settings, truth or planned.vehicle,
                                  _beyond_margin(args))
        settings = tracker.settings  # the scales margin_gains chose
    flight = fly_at_rate(planned, truth, settings, tracker)
    compare = None
    if args.compare_open:
        from dataclasses import replace

        compare = fly_at_rate(planned, truth, replace(settings, control="open",
                                                      feedback="truth"))
    return flight, compare


def _beyond_margin(args: argparse.Namespace):
    """With --beyond-margin, the writer of the one warning line a latency beyond the delay
    margin gets (the flight is flown); None without (refused: control/flight.checked_tracker)."""
    if not args.beyond_margin:
        return None

    def warn(line: str) -> None:
        sys.stderr.write(f"geoauv: warning: --latency {args.latency:g}: {line}; flown "
                         "(--beyond-margin)\n")

    return warn


def print_flight(info: dict, compare: Flight | None = None) -> None:
    """How the flight went, in plain words: the last line says whether it kept to the plan."""
    fe, me = info["final_error"], info["max_tracking_error"]
    how = ("continuous proof (open loop, no command rate)" if info["rate_hz"] == 0 else
           f"{info['control']} control, {info['feedback']} feedback, {info['rate_hz']:g} Hz")
    print(f"  flown on {info['truth_vehicle']}: {how}; saturated "
          f"{100 * info['saturated_fraction']:.1f} % of steps")
    print(f"  final error {fe['position_m']:.4f} m, {fe['attitude_deg']:.3f} deg, depth "
          f"{fe['depth_m']:.4f} m; max tracking error {me['position_m']:.4f} m, "
          f"{me['attitude_deg']:.3f} deg")
    if "lqr_scales" in info:
        from geoauv.control.flight import margin_scales_line

        print(f"  {margin_scales_line(info['lqr_scales'])}")
    if info.get("horizontal_position", "").startswith("open loop"):
        print("  horizontal position: open loop (nothing onboard measures it); the errors "
              "above include its drift")
    if compare is not None:
        oe = compare.result.final_error
        surfaced = (f"; reached the surface at t = {compare.t[-1]:.1f} s and stopped there"
                    if compare.surfaced else "")
        print(f"  open loop beside it: final error {oe['position_m']:.4f} m, "
              f"{oe['attitude_deg']:.3f} deg ({compare.result.flight}{surfaced})")
    tol = info["tolerance"]
    if info["flight"] == "within tolerance":
        print(f"  flight: within tolerance ({tol['position_m']:g} m, {tol['attitude_deg']:g} "
              f"deg)")
    else:
        print(f"  flight: OFF THE PLAN (final error beyond {tol['position_m']:g} m or "
              f"{tol['attitude_deg']:g} deg)")
