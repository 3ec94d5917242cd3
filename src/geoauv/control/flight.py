"""Fly a plan at the command rate: zero-order hold, a controller, the truth vehicle.

``fly(planned, truth, settings)`` is the closed loop of ``mission run``, ``plan`` and the
benchmarks. Every 1/rate s the controller reads its feedback -- the truth's state (with
optional noise), or what the onboard sensors and the estimator make of it
(:mod:`geoauv.control.sensors`) -- as it was ``latency_s`` ago, adds its correction to the
plan's feedforward, and allocates inside the thrust limits (:class:`geoauv.allocation.Allocator`,
then clipped: no command beyond a limit, ever); with ``quantize`` it sends whole NXT powers
(error diffusion through each motor's thrust curve). The truth vehicle integrates eq. (2.2)
under that thrust, held for the step. The planning model (``planned.vehicle``) and the flown
vehicle (``truth``) may differ; the controller only knows the model.

Samples inside a step come every 1/100 s (the telemetry rate): they feed the onboard sensors
and resolve the latency (rounded to that grid).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from geoauv import se3
from geoauv.allocation import Allocator, whole_power
from geoauv.control.linearize import tracking_error
from geoauv.control.lqr import (
    Weights,
    design_model,
    gains,
    horizontal_open_loop_costs,
    linear_models,
)
from geoauv.control.observer import ErrorObserver
from geoauv.control.pd import PDGains, pd_force
from geoauv.control.sensors import CALIBRATION_S, IMUS, OnboardSensors
from geoauv.errors import InputError
from geoauv.simulate import (
    SURFACE_TOLERANCE_M,
    allocate_rows,
    feedback_plan,
    fly_steps,
    integrate,
    make_rhs,
    planned_samples,
)
from geoauv.station.virtual import TELEMETRY_HZ, SensorModel
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]
CONTROLS = ("open", "lqr", "pd")
FEEDBACKS = ("truth", "onboard")
SATURATION_FRACTION = 0.999  # a thrust at >= 99.9 % of its limit counts as saturated


@dataclass(frozen=True)
class FlightSettings:
    """How a plan is flown (defaults: the issue's 20 Hz LQR on the true state).

    ``noise`` = (position m, attitude deg): standard deviations of the truth feedback.
    ``imu``: the onboard rate sensor, "gyro1" (HiTechnic, yaw only) or "imu3".
    """

    control: str = "lqr"
    feedback: str = "truth"
    rate_hz: float = 20.0
    quantize: bool = False
    latency_s: float = 0.0
    tolerance: tuple[float, float] = (0.05, 2.0)  # m, deg
    weights: Weights = field(default_factory=Weights)
    pd: PDGains = field(default_factory=PDGains)
    seed: int = 0
    noise: tuple[float, float] = (0.0, 0.0)
    imu: str = "gyro1"
    rtol: float = 1e-9
    disturbance: bool = False  # onboard LQR: estimate and cancel the acceleration the model
    # lacks (experimental: on the benchmark it made mission 1 worse, docs/control.md)

    def __post_init__(self) -> None:
        for value, allowed, option in ((self.control, CONTROLS, "--control"),
                                       (self.feedback, FEEDBACKS, "--feedback"),
                                       (self.imu, IMUS, "--imu")):
            if value not in allowed:
                raise InputError(f"{option} {value}: expected one of {', '.join(allowed)}")
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise InputError(f"--rate {self.rate_hz}: expected a positive number of Hz "
                             f"(0, the continuous proof, is flown by geoauv.runner.fly)")
        if not (math.isfinite(self.latency_s) and 0 <= self.latency_s <= 10):
            raise InputError(f"--latency {self.latency_s}: expected a number of s in [0, 10]")
        pos, att = self.tolerance
        if not (pos > 0 and att > 0 and math.isfinite(pos) and math.isfinite(att)):
            raise InputError(f"--tolerance {pos},{att}: expected two positive numbers "
                             f"(POS_M,ATT_DEG)")


@dataclass(frozen=True)
class FlightResult:
    """A flight sampled at the command steps: row k at t[k]; commands[k] held on
    [t[k], t[k+1]). ``states`` are (r, q, xi) of the flown vehicle (one more row than
    commands); ``plan_pose``/``plan_velocity`` the plan at the same times."""

    settings: FlightSettings
    truth_vehicle: str
    t: Array  # (K+1,) s
    commands: Array  # (K, n) N, commanded (nominal) thrust
    feedforward: Array  # (K, n) N, the plan's allocated thrust
    powers: Array | None  # (K, n) whole NXT powers when quantised
    states: Array  # (K+1, 13)
    plan_pose: Array  # (K+1, 4, 4)
    plan_velocity: Array  # (K+1, 6)
    saturated: Array  # (K,) bool: a thruster at its limit during the step
    horizontal_open_loop: bool
    final_error: dict[str, float]
    max_tracking_error: dict[str, float]
    surfaced: bool = False  # the flown vehicle reached the surface and the flight stopped

    @property
    def saturated_fraction(self) -> float:
        return float(self.saturated.mean()) if self.saturated.size else 0.0

    @property
    def flight(self) -> str:
        pos, att = self.settings.tolerance
        ok = self.final_error["position_m"] <= pos and self.final_error["attitude_deg"] <= att
        return "within tolerance" if ok else "off the plan"


def errors(plan_pose: Array, states: Array) -> tuple[Array, Array, Array]:
    """Position (m), attitude (deg) and depth (m) error of each flown state against the plan.

    The attitude error is the angle of R_p^T R from its chord (no arccos round-off)."""
    position = states[:, :3]
    w, x, y, z = (states[:, 3:7] / np.linalg.norm(states[:, 3:7], axis=1, keepdims=True)).T
    rot = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                    2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                    2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
                   axis=1).reshape(-1, 3, 3)  # se3.quat_to_matrix of every row
    pos_err = np.linalg.norm(position - plan_pose[:, :3, 3], axis=1)
    chord = np.linalg.norm(plan_pose[:, :3, :3] - rot, axis=(1, 2))
    att_err = np.degrees(2.0 * np.arcsin(np.clip(chord / (2.0 * math.sqrt(2.0)), 0.0, 1.0)))
    depth_err = np.abs(position[:, 2] - plan_pose[:, 2, 3])
    return pos_err, att_err, depth_err


def _error_dict(pos: float, att: float, depth: float) -> dict[str, float]:
    return {"position_m": float(pos), "attitude_deg": float(att), "depth_m": float(depth)}


def _pose(y: Array) -> Array:
    return se3.pose_matrix(y[:3], se3.quat_to_matrix(y[3:7]))


class _Feedback:
    """What the controller sees of the flown vehicle at each sample (truth or onboard)."""

    def __init__(self, settings: FlightSettings, truth: Vehicle, plan, y0: Array) -> None:
        self.settings, self.truth, self.plan = settings, truth, plan
        self.rng = np.random.default_rng(settings.seed)
        self.seen: list[tuple[Array, Array]] = []
        self.measured: list[tuple[float, Array, Array]] = []
        self.onboard = None
        if settings.feedback == "onboard":
            sensors = SensorModel(rng=np.random.default_rng(settings.seed + 1))
            start_yaw = float(se3.matrix_to_euler(_pose(y0)[:3, :3])[2])
            self.onboard = OnboardSensors(settings.imu, sensors, start_yaw)
            still = np.zeros(3)
            for j in range(int(CALIBRATION_S * TELEMETRY_HZ)):  # held still at the start
                self.onboard.update(j / TELEMETRY_HZ - CALIBRATION_S, y0, still)
        self.observe(0.0, y0, np.zeros(3))

    def observe(self, t: float, y: Array, nu_dot: Array) -> None:
        """Record what is seen of the state y at time t (nu_dot feeds the accelerometer)."""
        if self.onboard is not None:
            self.onboard.update(t, y, nu_dot)
            self.measured.append(self.onboard.measurement())
            self.seen.append(self.onboard.estimate(self.plan.pose(t), self.plan.body_velocity(t)))
            return
        pose, twist = _pose(y), y[7:].copy()
        pos_sd, att_sd = self.settings.noise
        if pos_sd or att_sd:
            wiggle = np.r_[self.rng.normal(0, pos_sd, 3), np.radians(self.rng.normal(0, att_sd, 3))]
            pose = pose @ se3.exp(wiggle)
        self.seen.append((pose, twist))


class Tracker:
    """The controller of one plan at one command rate, step by step (simulation and link).

    ``command(k, t_seen, pose, twist, measured)`` gives the thruster forces (N) of step k
    from what was seen at ``t_seen``: a pose and body twist, and for LQR on onboard feedback
    the raw measurement (depth m, gyro rates rad/s, specific force m/s^2) the Kalman filter
    takes.
    ``powers(u)`` turns forces into whole NXT powers by error diffusion (``quantize``).
    """

    def __init__(self, planned, settings: FlightSettings) -> None:
        self.settings, self.model, self.plan = settings, planned.vehicle, planned.plan
        self.dt = dt = 1.0 / settings.rate_hz
        self.steps = max(1, math.ceil(self.plan.duration * settings.rate_hz - 1e-9))
        self.t = np.arange(self.steps + 1) * dt
        mid = self.t[:-1] + 0.5 * dt
        self.allocator = allocator = Allocator(self.model)
        self.forces = self.plan.motion_forces(self.model)
        self.feedback_plan = None  # plan at the feedback samples, for the compiled loop
        sigma_mid, pose_mid, velocity_mid = planned_samples(self.plan, self.forces, mid)
        ff = allocate_rows(allocator, sigma_mid)
        self.feedforward = np.clip(ff, allocator.low, allocator.high)
        self.gain = self.observer = None
        if settings.control == "lqr":
            a_all, b_all = linear_models(design_model(self.model), pose_mid[:, :3, :3],
                                         velocity_mid, dt)
            q_all = (horizontal_open_loop_costs(settings.weights, pose_mid[:, :3, :3])
                     if settings.feedback == "onboard" else None)
            self.gain = gains(a_all, b_all, settings.weights, q_all)
            if settings.feedback == "onboard":
                self.observer = ErrorObserver(a_all, b_all, settings.imu, dt,
                                              settings.disturbance)
        self.last: Array | None = None  # the thrust applied at step k_last
        self.k_last = 0
        self.carried = np.zeros(len(self.model.thrusters))

    def command(self, k: int, t_seen: float, pose: Array, twist: Array,
                measured: tuple[float, Array, Array] | None = None) -> Array:
        e = None
        if self.observer is not None:  # LQG: the error from the Kalman filter
            if self.last is not None and k > self.k_last:  # steps missed on a slow link: one
                prior = _propagate(self.model, self.observer.error, self.last, self.plan,
                                   self.t[self.k_last], self.t[k])  # prediction over them
                for j in range(self.k_last, k):
                    self.observer.predict(j, self.last - self.feedforward[j],
                                          prior if j == k - 1 else None,
                                          self.plan.body_velocity(self.t[j])[3:])
            e = self.observer.correct(self.plan.pose(t_seen), self.plan.body_velocity(t_seen),
                                      *measured)
        u = _command(self.settings, self.model, self.allocator, self.feedforward[k], self.gain,
                     k, self.plan, t_seen, pose, twist, e,
                     None if self.observer is None else self.observer.disturbance)
        self.last, self.k_last = u, k
        return u

    def powers(self, u: Array) -> tuple[Array, Array]:
        """Whole NXT powers for the forces u (error carried to the next step) and the thrust
        (N) they give on the model's curves; the tracker remembers that thrust as applied."""
        powers = np.zeros(u.size, dtype=int)
        delivered = np.zeros(u.size)
        for j, thruster in enumerate(self.model.thrusters):
            motor, wanted = thruster.motor, u[j] + self.carried[j]
            powers[j], delivered[j] = whole_power(motor.curve_power, motor.curve_thrust, wanted)
            self.carried[j] = wanted - delivered[j]
        self.last = delivered
        return powers, delivered


def fly(planned, truth: Vehicle, settings: FlightSettings | None = None,
        tracker: Tracker | None = None) -> FlightResult:
    """Fly ``planned`` (a :class:`geoauv.runner.Planned`) on ``truth`` under ``settings``.

    ``tracker``: a Tracker of the same plan and settings, shared by many flights (the
    feedforward and gains do not depend on the truth); used where the compiled core flies
    (:func:`geoauv.simulate.fly_steps`: truth feedback without noise, no quantisation, open
    or LQR), a fresh one elsewhere."""
    settings = settings or FlightSettings()
    model, plan = planned.vehicle, planned.plan
    if len(truth.thrusters) != len(model.thrusters):
        raise InputError(f"truth vehicle {truth.name}: {len(truth.thrusters)} thrusters, the "
                         f"plan's {model.name} has {len(model.thrusters)} (apply the same "
                         f"failed thrusters)")
    compiled_ok = (settings.feedback == "truth" and settings.noise == (0.0, 0.0)
                   and not settings.quantize and settings.control in ("open", "lqr"))
    tracker = tracker if tracker is not None and compiled_ok else Tracker(planned, settings)
    dt, steps, t, allocator = tracker.dt, tracker.steps, tracker.t, tracker.allocator
    sub = max(1, round(TELEMETRY_HZ * dt))  # samples per step
    lag = round(settings.latency_s * sub / dt)  # samples between measurement and command
    _, plan_pose, plan_velocity = planned_samples(plan, tracker.forces, t)
    truth_matrix = truth.thruster_matrix
    start = plan.motions[0].start
    y = np.concatenate((start[:3, 3], se3.matrix_to_quat(start[:3, :3]), np.zeros(6)))
    compiled = None
    if compiled_ok:
        if tracker.feedback_plan is None:  # once per tracker
            tracker.feedback_plan = feedback_plan(plan, tracker.forces, t, sub)
        compiled = fly_steps(model, truth, allocator, y, t, tracker.feedforward,
                             tracker.feedback_plan, tracker.gain, settings.rtol,
                             SATURATION_FRACTION, sub, lag)
    if compiled is not None:  # the loop below, in the compiled core (same method)
        states, commands, saturated = compiled
        return _result(settings, truth, t, commands, tracker.feedforward, None, states,
                       plan_pose, plan_velocity, saturated, False)
    feedback = _Feedback(settings, truth, plan, y)
    states = np.zeros((steps + 1, 13))
    states[0] = y
    commands = np.zeros_like(tracker.feedforward)
    powers = np.zeros(commands.shape, dtype=int) if settings.quantize else None
    saturated = np.zeros(steps, dtype=bool)
    for k in range(steps):
        i = max(0, k * sub - lag)
        u = tracker.command(k, i * dt / sub, *feedback.seen[i],
                            feedback.measured[i] if feedback.measured else None)
        saturated[k] = bool(np.any(u >= SATURATION_FRACTION * allocator.high)
                            or np.any(u <= SATURATION_FRACTION * allocator.low))
        applied = u
        if powers is not None:
            powers[k], u = tracker.powers(u)
            applied = np.array([np.interp(pw, th.motor.curve_power, th.motor.curve_thrust)
                                for pw, th in zip(powers[k], truth.thrusters, strict=True)])
        commands[k] = u
        sigma = tuple((truth_matrix @ applied).tolist())
        times = np.minimum(t[k] + dt * np.arange(1, sub + 1) / sub, t[k + 1])
        piece = integrate(truth, lambda _t, s=sigma: s, y, t[k], t[k + 1], times,
                          settings.rtol, settings.rtol * 1e-3)
        rhs = make_rhs(truth, lambda _t, s=sigma: s) if feedback.onboard is not None else None
        for j in range(sub):
            yj = piece.state(j)
            feedback.observe(times[j], yj, None if rhs is None else
                             np.asarray(rhs(times[j], yj))[7:10])
        y = piece.state()
        states[k + 1] = y
    return _result(settings, truth, t, commands, tracker.feedforward, powers, states,
                   plan_pose, plan_velocity, saturated, settings.feedback == "onboard")


def _result(settings: FlightSettings, truth: Vehicle, t: Array, commands: Array,
            feedforward: Array, powers: Array | None, states: Array, plan_pose: Array,
            plan_velocity: Array, saturated: Array, horizontal_open_loop: bool) -> FlightResult:
    """The FlightResult, cut at the first command step that ends above the surface (the
    model has no free surface: the flight stops there and says so); the final error is
    against the planned end either way."""
    above = np.flatnonzero(states[:, 2] < -SURFACE_TOLERANCE_M)
    surfaced = above.size > 0
    end = int(above[0]) if surfaced else len(t) - 1
    goal = plan_pose[-1:]
    pos, att, depth = errors(plan_pose[:end + 1], states[:end + 1])
    fpos, fatt, fdepth = errors(goal, states[end:end + 1])
    rows = slice(None, end)
    return FlightResult(settings, truth.name, t[:end + 1], commands[rows], feedforward[rows],
                        None if powers is None else powers[rows], states[:end + 1],
                        plan_pose[:end + 1], plan_velocity[:end + 1], saturated[rows],
                        horizontal_open_loop, _error_dict(fpos[0], fatt[0], fdepth[0]),
                        _error_dict(pos.max(), att.max(), depth.max()), surfaced)


def _propagate(model: Vehicle, e: Array, u: Array, plan, t0: float, t1: float,
               rtol: float = 1e-7) -> Array | None:
    """The error at t1 of the state with error e at t0, flown by the model under u (N)
    (a prediction: a looser tolerance than the truth's integration is enough)."""
    g = plan.pose(t0) @ se3.exp(e[:6])
    y = np.concatenate((g[:3, 3], se3.matrix_to_quat(g[:3, :3]), plan.body_velocity(t0) + e[6:]))
    sigma = tuple((model.thruster_matrix @ u).tolist())
    if not (np.all(np.isfinite(y)) and np.abs(e).max() < 1e3):
        return None  # a filter that has diverged: the linear prediction carries on
    y = integrate(model, lambda _t: sigma, y, t0, t1, [t1], rtol, rtol * 1e-3).state()
    return tracking_error(plan.pose(t1), plan.body_velocity(t1), _pose(y), y[7:])


def _command(settings: FlightSettings, model: Vehicle, allocator: Allocator, u_ff: Array,
             gain: Array | None, k: int, plan, t_seen: float, pose: Array,
             twist: Array, e: Array | None = None, d: Array | None = None) -> Array:
    """The step's thruster forces (N): feedforward plus the controller's correction,
    allocated with the same generalized force inside the limits, then clipped to them.
    ``e``: the error estimate when an observer gives it (else from pose and twist); ``d``:
    its estimate of the acceleration the model lacks, cancelled by the force -M d."""
    if settings.control == "open":
        return u_ff.copy()
    plan_pose, plan_twist = plan.pose(t_seen), plan.body_velocity(t_seen)
    if settings.control == "lqr":
        if e is None:
            e = tracking_error(plan_pose, plan_twist, pose, twist)
        sigma = allocator.matrix @ (u_ff - gain[k] @ e)
        if d is not None:
            sigma = sigma - model.metric @ d
    else:
        sigma = allocator.matrix @ u_ff + pd_force(model, settings.pd, plan_pose, plan_twist,
                                                   pose, twist)
    return np.clip(allocator.bounded(sigma)[0], allocator.low, allocator.high)
