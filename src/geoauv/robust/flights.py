"""One flight of a plan on one sampled truth, and its outcome (errors against the plan).

Every flight is issue 12's :func:`geoauv.control.flight.fly` at the command rate (open loop:
the plan's allocated thrusts held for each step; LQR or PD: closed loop), the same call that
``geoauv mission run --truth`` makes, so the worst sample's vehicle file flies again exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from geoauv.options import DEFAULT_DISTURBANCE_GAIN
from geoauv.robust.uncertainty import AXES
from geoauv.runner import Planned
from geoauv.sensing.onboard import SensorErrors
from geoauv.simulate import planned_samples
from geoauv.vehicle import Vehicle

if TYPE_CHECKING:  # the controller is imported when a sample is flown
    from geoauv.control.lqr import Weights

OUTCOMES = ("success", "final_position_m", "final_attitude_deg", "max_position_m",
            "max_attitude_deg", "saturated_fraction")
FIGURE_RATE = 10.0  # Hz, the plan drawn in the tube figure


@dataclass(frozen=True)
class FlightOptions:
    """How every sample is flown (issue 12's FlightSettings) and the tolerance (m, deg) of
    the final pose that counts as a success; latency, jitter and noise are the nominal values
    an uncertainty file may spread. The rest is every sample's: the onboard rate sensor, whole
    NXT powers, the latency predictor, the LQR's Bryson scales (None: the mission file's
    [control] table, else the defaults), the disturbance observer's gain and the filter's
    learnt inertia (FlightSettings' fields of the same names)."""

    control: str = "open"
    feedback: str = "truth"
    rate_hz: float = 20.0
    latency_s: float = 0.0
    tolerance: tuple[float, float] = (0.05, 2.0)
    rtol: float = 1e-9
    jitter_s: float = 0.0
    noise: tuple[float, float] = (0.0, 0.0)  # m, deg: sd of the truth feedback
    imu: str = "gyro1"
    quantize: bool = False
    predict: bool = False
    weights: Weights | None = None
    disturbance_gain: float = DEFAULT_DISTURBANCE_GAIN
    learn_inertia: bool = False


def unread(options: FlightOptions, column: str) -> bool:
    """Whether the flights of ``options`` never read the sampled ``column``: the truth
    feedback's noise on onboard feedback or in open loop, the onboard sensors' errors
    without onboard feedback, the latency (when the feedback is read) in open loop. Such a
    column changes no outcome; its rank correlation would only rank the noise."""
    if column.startswith("sensor."):
        return options.feedback != "onboard" or options.control == "open"
    if column.startswith("feedback."):
        return options.feedback != "truth" or options.control == "open"
    return column == "command.latency_s" and options.control == "open"


def nominal_flight(options: FlightOptions, sensors: SensorErrors) -> dict[str, float]:
    """The flight and sensor parameters of the uncertainty file at their nominal values."""
    out = {"command.latency_s": options.latency_s, "command.jitter_s": options.jitter_s,
           "feedback.position_noise_m": options.noise[0],
           "feedback.attitude_noise_deg": options.noise[1]}
    for name in SensorErrors.FIELDS:
        out[f"sensor.{name}"] = getattr(sensors, name)
    for axis, bias in zip(AXES, sensors.accel_bias_counts, strict=True):
        out[f"sensor.accel_bias_{axis}"] = bias
    return out


def sensors_of(flight: dict[str, float]) -> SensorErrors:
    """The sensor errors of a sample's flight parameters (nominal_flight's names)."""
    return SensorErrors(**{name: flight[f"sensor.{name}"] for name in SensorErrors.FIELDS},
                        accel_bias_counts=tuple(flight[f"sensor.accel_bias_{a}"]
                                                for a in AXES))


class PlanContext:
    """What every flight of one plan shares, computed once per worker process: the plan, the
    nominal truth the samples are drawn around (and its sensors' errors), and issue 12's
    Trackers (feedforward, gains), one for each FlightOptions flown."""

    def __init__(self, planned: Planned, truth: Vehicle,
                 sensors: SensorErrors | None = None) -> None:
        self.planned, self.truth = planned, truth
        self.sensors = sensors or SensorErrors()  # the nominal truth's sensors
        plan = planned.plan
        times = np.linspace(0.0, plan.duration, int(plan.duration * FIGURE_RATE) + 1)
        _, self.plan_pose, _ = planned_samples(plan, plan.motion_forces(planned.vehicle), times)
        self.trackers: dict[FlightOptions, object] = {}

    def tracker(self, options: FlightOptions):
        """issue 12's Tracker of ``options`` (the same for every sample of the run), made
        once: in the parent before the local worker processes fork, so they inherit it."""
        from geoauv.control.flight import Tracker

        if options not in self.trackers:
            self.trackers[options] = Tracker(self.planned, self.settings(options))
        return self.trackers[options]

    def settings(self, options: FlightOptions, flight: dict[str, float] | None = None):
        """issue 12's FlightSettings of a sample (:func:`flight_settings`) with the mission
        file's LQR scales."""
        return flight_settings(options, flight, self.planned.mission.control_weights)


def flight_settings(options: FlightOptions, flight: dict[str, float] | None = None,
                    weights: Weights | None = None):
    """issue 12's FlightSettings of a sample (its latency, jitter, noise, sensors and seed
    when given; the nominal flight otherwise); ``weights``: the mission file's LQR scales,
    flown unless ``options.weights`` is given."""
    from geoauv.control.flight import FlightSettings
    from geoauv.control.lqr import Weights

    o = options
    every = dict(control=o.control, feedback=o.feedback, rate_hz=o.rate_hz,
                 tolerance=o.tolerance, rtol=o.rtol, imu=o.imu, quantize=o.quantize,
                 predict=o.predict, weights=o.weights or weights or Weights(),
                 disturbance_gain=o.disturbance_gain, learn_inertia=o.learn_inertia)
    if flight is None:
        return FlightSettings(**every, latency_s=o.latency_s, jitter_s=o.jitter_s,
                              noise=o.noise)
    return FlightSettings(**every, latency_s=flight["command.latency_s"],
                          seed=int(flight["seed"]), jitter_s=flight["command.jitter_s"],
                          noise=(flight["feedback.position_noise_m"],
                                 flight["feedback.attitude_noise_deg"]),
                          sensors=sensors_of(flight))


def fly_sample(ctx: PlanContext, vehicle: Vehicle, flight: dict[str, float],
               options: FlightOptions):
    """issue 12's FlightResult of one sample."""
    from geoauv.control.flight import fly

    return fly(ctx.planned, vehicle, ctx.settings(options, flight), ctx.tracker(options))


def outcome(ctx: PlanContext, vehicle: Vehicle, flight: dict[str, float],
            options: FlightOptions) -> dict[str, float]:
    """Fly one sample and measure it against the plan."""
    return measured(fly_sample(ctx, vehicle, flight, options))


def measured(result) -> dict[str, float]:
    """The outcomes (OUTCOMES) of issue 12's FlightResult of a sample, and ``surfaced`` (1/0:
    the flight reached the surface and stopped there)."""
    final, worst = result.final_error, result.max_tracking_error
    return {"success": float(result.flight == "within tolerance"),
            "final_position_m": final["position_m"], "final_attitude_deg": final["attitude_deg"],
            "max_position_m": worst["position_m"], "max_attitude_deg": worst["attitude_deg"],
            "saturated_fraction": result.saturated_fraction,
            "surfaced": float(result.surfaced)}
