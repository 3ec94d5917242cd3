"""Issue 28's table: plans made on `lauv` flown on `lauv-as-built` (the identification's
vehicle: pitch inertia a tenth of the model's, rotational drags a thousandth) with LQR on
onboard feedback, whole NXT powers, and a link's latency and jitter.

Run: ``.venv/bin/python benchmarks/bench_as_built.py [--seeds 5] [--latencies 0.03,0.05]
[--jitter 0.02] [--imus gyro1,imu3] [--plans mission1,...] [--predict]
[--lqr-scales ...] [--margin-gains] [--learn-inertia]``. Prints one
Markdown row per plan, latency and sensor: the delay margin of the loop on the truth
(:mod:`geoauv.control.margin`: ``mission run`` refuses a latency beyond it), and over the
sensor-noise seeds 0..N-1 the worst attitude error (deg) and depth error (m) along the
flight, how many flights stayed within 3 deg and 5 cm throughout (the issue's target), the
pitch responsiveness the disturbance observer learnt (c: the vehicle answers 1 + c times
what the model predicts; gyro1 estimates yaw only) and the CPU time per flight. With
``--margin-gains`` the LQR's attitude and rate scales are the stiffest multiple of the given
ones whose delay margin covers the latency and the jitter
(:func:`geoauv.control.flight.margin_tracker`), shown in a last column.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from bench_control import PLANS_HELP, chosen_plans

from geoauv.control.flight import FlightSettings, Tracker, fly, margin_tracker
from geoauv.control.lqr import Weights
from geoauv.control.margin import delay_margin
from geoauv.sensing.models import TELEMETRY_HZ
from geoauv.vehicle import Vehicle

ATTITUDE_DEG, DEPTH_M = 3.0, 0.05  # issue 28's target, throughout the flight


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--latencies", default="0.03,0.05")
    parser.add_argument("--jitter", type=float, default=0.02,
                        help="largest extra delay of a command within its step (s)")
    parser.add_argument("--imus", default="gyro1,imu3")
    parser.add_argument("--plans", default="", help=PLANS_HELP)
    parser.add_argument("--predict", action="store_true", help="the latency predictor on")
    parser.add_argument("--lqr-scales", default="",
                        help="LQR Bryson scales POS_M,ATT_DEG,VEL_M_S,RATE_DEG_S,THRUST_N,TERMINAL "
                        "(default: geoauv's)")
    parser.add_argument("--identified", default="",
                        help="vehicle of an identification: the observer keeps its "
                        "responsiveness on the axes the sensors do not learn")
    parser.add_argument("--learn-inertia", action="store_true",
                        help="the Kalman filter learns the pitch responsiveness and drag share "
                        "no gyro measures (gyro1 without --identified)")
    parser.add_argument("--margin-gains", action="store_true",
                        help="soften the LQR's attitude and rate scales until the delay "
                        "margin covers the latency and the jitter (margin_tracker)")
    args = parser.parse_args()
    truth = Vehicle.load("lauv-as-built")
    weights = (Weights(*(float(v) for v in args.lqr_scales.split(","))) if args.lqr_scales
               else Weights())
    chosen = chosen_plans(parser, args.plans)
    print(f"LQR on onboard feedback, quantised, jitter {args.jitter:g} s, truth lauv-as-built, "
          f"seeds 0..{args.seeds - 1}, predictor {'on' if args.predict else 'off'}, LQR scales "
          f"{','.join(f'{getattr(weights, n):g}' for n in Weights.FIELDS)}")
    print("| plan | latency s | delay margin s | sensor | worst attitude deg | worst depth m | "
          "within 3 deg and 5 cm | learnt pitch c | CPU s/flight |"
          + (" LQR attitude, rate scales |" if args.margin_gains else ""))
    print("|---|---|---|---|---|---|---|---|---|" + ("---|" if args.margin_gains else ""))
    for name, planned in chosen.items():
        for latency in (float(v) for v in args.latencies.split(",")):
            for imu in args.imus.split(","):
                settings = FlightSettings(control="lqr", feedback="onboard", imu=imu,
                                          quantize=True, latency_s=latency,
                                          jitter_s=args.jitter, predict=args.predict,
                                          weights=weights, **given(args.identified),
                                          learn_inertia=(args.learn_inertia and imu == "gyro1"
                                                         and not args.identified))
                tracker = (margin_tracker(planned, settings, truth) if args.margin_gains
                           else Tracker(planned, settings))
                settings = tracker.settings
                margin = delay_margin(tracker, truth, round(TELEMETRY_HZ * tracker.dt))
                att, depth, learnt, cpu = [], [], [], 0.0
                for seed in range(args.seeds):
                    start = time.process_time()
                    flown = fly(planned, truth, FlightSettings(**{**settings.__dict__,
                                                                  "seed": seed}), tracker)
                    cpu += time.process_time() - start
                    att.append(flown.max_tracking_error["attitude_deg"])
                    depth.append(flown.max_tracking_error["depth_m"])
                    learnt.append(flown.learnt["excess"][4] if flown.learnt else np.nan)
                within = sum(a <= ATTITUDE_DEG and d <= DEPTH_M
                             for a, d in zip(att, depth, strict=True))
                print(f"| {name} | {latency:g} | {margin:g} | {imu} | {max(att):.2f} | "
                      f"{max(depth):.3f} | "
                      f"{within} of {args.seeds} | {np.nanmean(learnt):.2f} | "
                      f"{cpu / args.seeds:.2f} |"
                      + (f" {settings.weights.attitude_deg:g} deg, "
                         f"{settings.weights.rate_deg_s:g} deg/s |" if args.margin_gains
                         else ""), flush=True)


def given(identified: str) -> dict:
    """FlightSettings' ``identified`` vehicle ("": none)."""
    if not identified:
        return {}
    return {"identified": Vehicle.load(identified)}


if __name__ == "__main__":
    main()
