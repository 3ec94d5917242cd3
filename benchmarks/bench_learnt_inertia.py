"""What the Kalman filter's learnt pitch inertia (``--learn-inertia``) comes to on a vehicle
whose pitch is the model's and on the one whose pitch is not: missions 1 and 3 planned on
`lauv`, LQR on onboard feedback with the one-axis gyro, flown on `lauv` itself (the truth
is the model: c = 0, s = 0) and on `lauv-as-built` (c = 8.88, the identification's inertia
ratio; s = 1 - (1 + c) D_vehicle / D_model, about 1), both at the table's settings of
``bench_as_built.py`` (whole powers, 30 ms of latency, 20 ms of jitter, the predictor, its
LQR scales) and on `lauv` also at ``bench_control.py``'s (no latency, default scales).

Run: ``.venv/bin/python benchmarks/bench_learnt_inertia.py [--seeds 3] [--noiseless]
[--prior 10] [--walk 1e-4]``. Prints one Markdown row per plan, truth and settings: over the
sensor-noise seeds 0..N-1 the filter's learnt pitch c (mean, range), its standard deviation
at the end, the drag share s (mean) and the worst attitude error (deg). ``--noiseless``
flies the sensors without noise (the accelerometer still rounds to its counts);
``--prior`` and ``--walk`` replace c's prior variance (``observer.EXCESS_PRIOR``) and the
variance a step adds to it (``observer.EXCESS_WALK``) for the experiment.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np
from bench_control import plans

from geoauv.control import flight, observer
from geoauv.control.flight import FlightSettings, fly
from geoauv.control.lqr import Weights
from geoauv.sensing.onboard import SensorErrors
from geoauv.vehicle import Vehicle

TABLE = dict(quantize=True, latency_s=0.03, jitter_s=0.02, predict=True,
             weights=Weights(0.005, 2, 0.05, 20, 0.3, 10))  # bench_as_built's command


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--noiseless", action="store_true")
    parser.add_argument("--prior", type=float, default=observer.EXCESS_PRIOR[0])
    parser.add_argument("--walk", type=float, default=observer.EXCESS_WALK)
    args = parser.parse_args()
    prior = (args.prior, observer.EXCESS_PRIOR[1])
    flight.EXCESS_PRIOR = observer.EXCESS_PRIOR = prior
    observer.EXCESS_WALK = args.walk
    sensors = (SensorErrors(gyro_noise_deg_s=0.0, accel_noise_counts=0.0,
                            pressure_noise_pa=0.0) if args.noiseless else SensorErrors())
    said = "without noise" if args.noiseless else "as shipped"
    print(f"gyro1, --learn-inertia, seeds 0..{args.seeds - 1}, c's prior variance "
          f"{args.prior:g}, walk {args.walk:g}, sensors {said}")
    print("| plan | truth | settings | learnt pitch c (mean, range) | sd of c | drag share s | "
          "worst attitude deg |")
    print("|---|---|---|---|---|---|---|")
    all_plans, as_built = plans(), Vehicle.load("lauv-as-built")
    for name in ("mission1", "mission3"):
        planned = all_plans[name]
        for truth, label, extra in ((planned.vehicle, "lauv (c = 0)", {}),
                                    (planned.vehicle, "lauv (c = 0)", TABLE),
                                    (as_built, "lauv-as-built (c = 8.88)", TABLE)):
            c, sd, s, worst = [], [], [], 0.0
            for seed in range(args.seeds):
                base = FlightSettings(control="lqr", feedback="onboard", imu="gyro1",
                                      seed=seed, learn_inertia=True, sensors=sensors)
                result = fly(planned, truth, replace(base, **extra))
                learnt = result.learnt["filter"]
                c.append(learnt["excess"][0])
                sd.append(learnt["excess_sd"][0])
                s.append(learnt["drag_share"][0])
                worst = max(worst, result.max_tracking_error["attitude_deg"])
            settings = "table (30 ms)" if extra else "bench_control"
            print(f"| {name} | {label} | {settings} | {np.mean(c):.2f} ({min(c):.2f} to "
                  f"{max(c):.2f}) | {np.mean(sd):.2f} | {np.mean(s):.2f} | {worst:.2f} |",
                  flush=True)


if __name__ == "__main__":
    main()
