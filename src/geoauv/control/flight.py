"""Fly a plan at the command rate: zero-order hold, a controller, the truth vehicle.

``fly(planned, truth, settings)`` is the closed loop of ``mission run``, ``plan`` and the
benchmarks. Every 1/rate s the controller reads its feedback -- the truth's state (with
optional noise), or what the onboard sensors and the estimator make of it
(:mod:`geoauv.sensing.onboard`) -- as it was ``latency_s`` ago, adds its correction to the
plan's feedforward, and allocates inside the thrust limits (:class:`geoauv.allocation.Allocator`,
then clipped: no command beyond a limit, ever); with ``quantize`` it sends whole NXT powers
(error diffusion through each motor's thrust curve). The truth vehicle integrates eq. (2.2)
under that thrust, held for the step. The planning model (``planned.vehicle``) and the flown
vehicle (``truth``) may differ; the controller only knows the model.

The truth's actuators (issue 13): its thrusters deliver min(max(u, low), high) of the command
u within *their own* limits, times their efficiency; a command arrives ``jitter`` late within
its step (a random delay per step, uniform in [0, jitter_s], at most the step; the previous
thrust is held until then).

Samples inside a step come every 1/100 s (the telemetry rate): they feed the onboard sensors
and resolve the latency (rounded to that grid).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from geoauv import se3
from geoauv.allocation import Allocator
from geoauv.blas import single_threaded
from geoauv.control.disturbance import (
    DEFAULT_GAIN,
    TRUTH_AXES,
    DisturbanceObserver,
    interval_correction,
    velocity_response_inverse,
)
from geoauv.control.linearize import tracking_error
from geoauv.control.lqr import (
    Weights,
    design_model,
    gains,
    horizontal_open_loop_costs,
    linear_models,
)
from geoauv.control.margin import (
    check_latency,
    covers,
    feedback_samples,
    refusal,
    warn_beyond_margin,
)
from geoauv.control.observer import ErrorObserver, learning_state, own_acceleration
from geoauv.control.pd import PDGains, pd_force
from geoauv.core import kalman, laws, lie, loop, onboard, reference_only
from geoauv.core.allocation import allocation, curves, mat_vec, powers_thrust, quantise
from geoauv.core.arrays import kernel_array
from geoauv.core.forcing import held
from geoauv.core.integrator import Tolerance
from geoauv.core.rigid_body import of_vehicle
from geoauv.errors import InputError
from geoauv.options import CONTROLS, FEEDBACKS  # noqa: F401 (re-exported: the choices)
from geoauv.sensing.models import TELEMETRY_HZ
from geoauv.sensing.onboard import (
    CALIBRATION_S,
    IMUS,
    OnboardSensors,
    SensorErrors,
    sensors_tuple,
)
from geoauv.simulate import (
    SURFACE_TOLERANCE_M,
    allocate_rows,
    bounded_thrust,
    feedback_plan,
    held_force,
    integrate,
    kernel_allocation,
    make_rhs,
    planned_samples,
    relative,
)
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]
SATURATION_FRACTION = laws.SATURATION  # a thrust at >= 99.9 % of its limit counts as saturated
LAWS = {"open": laws.OPEN, "lqr": laws.LQR, "pd": laws.PD}
PREDICT_BEYOND_LATENCY = 1.0  # steps: the predictor carries an estimate at most the
# latency and one command step (an estimate older than that -- telemetry lost on a real
# link, station/fly.py, which stops the flight after TELEMETRY_GAP_S -- is not extrapolated
# further: its first-order prediction grows with the reach)


@dataclass(frozen=True)
class FlightSettings:
    """How a plan is flown (defaults: the issue's 20 Hz LQR on the true state).

    ``noise`` = (position m, attitude deg): standard deviations of the truth feedback.
    ``imu``: the onboard rate sensor, "gyro1" (HiTechnic, yaw only) or "imu3".
    ``jitter_s``: largest extra delay of a command within its step (s); ``sensors``: the
    onboard sensors' noise and biases (the truth vehicle's ``[sensors]``).
    ``identified``: the vehicle an identification found (``geoauv identify vehicle``), for
    LQR on onboard feedback: the feedforward is the plan's motion on it (eq. (2.2) inverse
    dynamics with its metric, drag and restoring forces, allocated on the same thrusters), the
    Kalman filter predicts with it instead of the plan's model, and the disturbance observer
    keeps its responsiveness (:func:`identified_excess`) on the axes its sensors do not let it
    learn (the thesis's gyro measures yaw alone); the plan and the LQR gains stay the model's.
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
    disturbance_gain: float = DEFAULT_GAIN  # LQR: the disturbance observer's gain (0: off)
    jitter_s: float = 0.0
    sensors: SensorErrors = field(default_factory=SensorErrors)
    predict: bool = False  # LQR: act on the error predicted over the latency
    identified: Vehicle | None = None
    learn_inertia: bool = False  # LQR on onboard feedback without an identification: the
    # Kalman filter learns the roll and pitch responsiveness and drag shares no gyro measures
    margin_gains: bool = False  # LQR: its attitude and rate scales chosen before the flight
    # from the delay margin (margin_tracker; ``weights`` then holds the scales chosen)

    def __post_init__(self) -> None:
        for value, allowed, name in ((self.control, CONTROLS, "control"),
                                     (self.feedback, FEEDBACKS, "feedback"),
                                     (self.imu, IMUS, "imu")):
            if value not in allowed:
                raise InputError(f"expected one of {', '.join(allowed)}", field=name,
                                 value=value)
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise InputError("expected a positive number of Hz (0, the continuous proof, is "
                             "flown by geoauv.runner.fly)", field="rate_hz", value=self.rate_hz)
        for name in ("latency_s", "jitter_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0 <= value <= 10):
                raise InputError("expected a number of s in [0, 10]", field=name, value=value)
        if not (math.isfinite(self.disturbance_gain) and 0 <= self.disturbance_gain <= 1):
            raise InputError("expected a number in [0, 1] (0: no disturbance observer)",
                             field="disturbance_gain", value=self.disturbance_gain)
        if self.predict and (self.control != "lqr" or not self.disturbance_gain):
            raise InputError("the latency predictor is LQR's with its disturbance observer "
                             f"(control lqr, disturbance_gain > 0; given {self.control}, "
                             f"{self.disturbance_gain:g})", field="predict", value=True)
        if self.margin_gains and self.control != "lqr":
            raise InputError(f"gains chosen from the delay margin are LQR's (given "
                             f"{self.control})", field="margin_gains", value=True)
        self._check_identified()
        if self.learn_inertia and (self.control != "lqr" or self.feedback != "onboard"
                                   or self.identified is not None or self.imu != "gyro1"):
            raise InputError("the filter learns the inertia for LQR on onboard feedback "
                             "with the one-axis gyro (imu3 measures the rate it would "
                             "learn), without an identified vehicle (given "
                             f"{self.control}, {self.feedback}, {self.imu}, identified "
                             f"{self.identified.name if self.identified else 'none'})",
                             field="learn_inertia", value=True)
        pos, att = self.tolerance
        if not (pos > 0 and att > 0 and math.isfinite(pos) and math.isfinite(att)):
            raise InputError("expected two positive numbers (POS_M,ATT_DEG)",
                             field="tolerance", value=f"{pos},{att}")


    def _check_identified(self) -> None:
        if self.identified is None:
            return
        if self.control != "lqr" or self.feedback != "onboard" or not self.disturbance_gain:
            raise InputError("an identified vehicle is for LQR's estimator on onboard "
                             "feedback with its disturbance observer (control lqr, feedback "
                             f"onboard, disturbance_gain > 0; given {self.control}, "
                             f"{self.feedback}, {self.disturbance_gain:g})",
                             field="identified", value=self.identified.name)


def same_thrusters(model: Vehicle, identified: Vehicle) -> None:
    """An identification of ``model`` finds its mass, added mass and drag, not its thrusters:
    InputError (field ``identified``) unless the thruster matrices T (6 x n, section 4.2)
    agree, to 1e-9."""
    want, got = model.thruster_matrix, identified.thruster_matrix
    if got.shape != want.shape or not np.allclose(got, want, rtol=0.0, atol=1e-9):
        raise InputError(f"{identified.name}'s thrusters ({got.shape[1]}, T differing by "
                         f"{_difference(got, want)}) are not {model.name}'s ({want.shape[1]}): "
                         f"expected an identification of {model.name}, with its thrusters",
                         field="identified", value=identified.name)


def _difference(got, want) -> str:
    return "shape" if got.shape != want.shape else f"{np.abs(got - want).max():.3g}"


def identified_excess(model: Vehicle, identified: Vehicle) -> tuple[float, ...]:
    """The responsiveness c per body axis of the ``identified`` vehicle to commands designed
    on ``model``: (G_identified^-1)_aa / (G_model^-1)_aa - 1 (the model's inertia over the
    identified one, less one; e.g. the thesis's pitch inertia 0.2213 against the parts'
    0.0224: c = 8.88), within the observer's EXCESS_RANGE."""
    low, high = laws.EXCESS_RANGE
    c = np.diag(identified.metric_inverse) / np.diag(model.metric_inverse) - 1.0
    return tuple(float(v) for v in np.clip(c, low, high))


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
    delivered: Array | None = None  # (K, n) N, the truth's thrust: the command within its limits
    learnt: dict | None = None  # LQR's disturbance observer at the end (:func:`learnt_summary`)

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

    The attitude error is the angle of R_p^T R (:func:`geoauv.se3.attitude_angle`)."""
    position = states[:, :3]
    rot = lie.quat_matrices(np.ascontiguousarray(states[:, 3:7], dtype=float))
    pos_err = np.linalg.norm(position - plan_pose[:, :3, 3], axis=1)
    att_err = np.degrees(se3.attitude_angle(plan_pose[:, :3, :3], rot))
    depth_err = np.abs(position[:, 2] - plan_pose[:, 2, 3])
    return pos_err, att_err, depth_err


def _error_dict(pos: float, att: float, depth: float) -> dict[str, float]:
    return {"position_m": float(pos), "attitude_deg": float(att), "depth_m": float(depth)}


def _pose(y: Array) -> Array:
    return se3.pose_matrix(y[:3], se3.quat_to_matrix(y[3:7]))


class _Feedback:
    """What the controller sees of the flown vehicle at each sample (truth or onboard);
    ``wiggles``: the pose noise (v m, w rad) of each truth-feedback sample (:func:`_noise`);
    ``draws``: the onboard sensors' noise of each sample (:func:`_sensor_draws`)."""

    def __init__(self, settings: FlightSettings, plan, y0: Array, wiggles: Array,
                 draws: Array) -> None:
        self.settings, self.plan, self.wiggles = settings, plan, wiggles
        self.seen: list[tuple[Array, Array]] = []
        self.measured: list[tuple[Array, float, Array, Array]] = []
        self.onboard = None
        if settings.feedback == "onboard":
            self.onboard = OnboardSensors(settings.imu, settings.sensors.model(None),
                                          _start_yaw(y0), settings.sensors, draws)
            still = np.zeros(3)
            for j in range(int(CALIBRATION_S * TELEMETRY_HZ)):  # held still at the start
                self.onboard.update(j / TELEMETRY_HZ - CALIBRATION_S, y0, still)
        self.observe(0.0, y0, np.zeros(3))

    def observe(self, t: float, y: Array, nu_dot: Array) -> None:
        """Record what is seen of the state y at time t (nu_dot feeds the accelerometer)."""
        if self.onboard is not None:
            self.onboard.update(t, y, nu_dot)
            self.measured.append((*self.onboard.measurement(), self.onboard.force.copy()))
            self.seen.append(self.onboard.estimate(self.plan.pose(t), self.plan.body_velocity(t)))
            return
        pose, twist = _pose(y), y[7:].copy()
        if self.wiggles.shape[0]:
            pose = pose @ se3.exp(self.wiggles[len(self.seen)])
        self.seen.append((pose, twist))


def _start_yaw(y0: Array) -> float:
    """The heading (rad) of the state y0: what the onboard estimate starts from."""
    return float(se3.matrix_to_euler(_pose(y0)[:3, :3])[2])


def _sensor_draws(settings: FlightSettings, samples: int) -> Array:
    """The onboard sensors' standard normal draws (calibration and ``samples`` flight samples,
    seven each: :data:`geoauv.core.onboard.NOISE`), from the flight's seed + 1; none on the
    truth feedback."""
    if settings.feedback != "onboard":
        return np.zeros((0, onboard.NOISE))
    rows = int(CALIBRATION_S * TELEMETRY_HZ) + samples
    return np.random.default_rng(settings.seed + 1).standard_normal((rows, onboard.NOISE))


JITTER_STREAM = 1  # spawn key, under the flight's seed, of the commands' random delays


def _noise(settings: FlightSettings, samples: int) -> Array:
    """The truth feedback's pose noise (v m, w rad) of each sample, drawn from the flight's
    seed (position sd, then attitude sd, three each); no rows without noise."""
    pos_sd, att_sd = settings.noise
    if settings.feedback != "truth" or not (pos_sd or att_sd):
        return np.zeros((0, 6))
    z = np.random.default_rng(settings.seed).standard_normal((samples, 6))
    return np.column_stack((pos_sd * z[:, :3], np.radians(att_sd * z[:, 3:])))


def _delays(settings: FlightSettings, steps: int, dt: float) -> Array:
    """Each step's command arrives this much after the step begins (s): uniform in
    [0, jitter_s), at most the step, drawn from SeedSequence(seed, spawn_key=(1,))."""
    if not settings.jitter_s:
        return np.zeros(steps)
    rng = np.random.default_rng(np.random.SeedSequence(settings.seed,
                                                       spawn_key=(JITTER_STREAM,)))
    return np.minimum(settings.jitter_s * rng.random(steps), dt)


def _hold(truth: Vehicle, matrix: Array, thrust: Array, y: Array, span: tuple[float, float],
          samples: Array, rtol: float, feedback: _Feedback) -> Array:
    """The truth (thruster matrix ``matrix``) from y at t0 to t1 (``span``) under the
    thrusters' forces
    ``thrust`` (N) held (the compiled DOP853 unless GEOAUV_REFERENCE=1; on onboard feedback
    stepping to the drag's kinks, :func:`flight_tolerance`); the states at ``samples`` are
    observed."""
    forcing, t1 = held_force(matrix, thrust), span[1]
    times = samples if samples.size and samples[-1] == t1 else np.append(samples, t1)
    tol = flight_tolerance(rtol, feedback.onboard is not None)
    piece = integrate(truth, forcing, y, span, times, tol)
    rhs = make_rhs(truth, forcing) if feedback.onboard is not None else None
    for j, tj in enumerate(samples):
        yj = piece.state(j)
        feedback.observe(tj, yj, None if rhs is None else np.asarray(rhs(tj, yj))[7:10])
    return piece.state()


class _RememberedPlan:
    """The plan, with the pose and body twist at each time asked remembered (read-only
    arrays; up to :data:`REMEMBERED` times): a flight asks for the same sample times at every
    step, and the flights of one tracker for the same ones again."""

    REMEMBERED = 50_000

    def __init__(self, plan) -> None:
        self._plan, self._poses, self._twists = plan, {}, {}

    def __getattr__(self, name: str):
        return getattr(self._plan, name)

    def pose(self, t: float) -> Array:
        return self._remember(self._poses, self._plan.pose, t)

    def body_velocity(self, t: float) -> Array:
        return self._remember(self._twists, self._plan.body_velocity, t)

    def _remember(self, memo: dict, function, t: float) -> Array:
        value = memo.get(t)
        if value is None:
            value = np.asarray(function(t), dtype=float)
            value.flags.writeable = False
            if len(memo) < self.REMEMBERED:
                memo[t] = value
        return value


class Tracker:
    """The controller of one plan at one command rate, step by step (simulation and link).

    ``command(k, t_seen, pose, twist, measured)`` gives the thruster forces (N) of step k
    from what was seen at ``t_seen``: a pose and body twist, and for LQR on onboard feedback
    the measurement (attitude R, depth m, gyro rates rad/s, specific force m/s^2) of which
    the Kalman filter takes the raw readings (depth, rates, force).
    ``powers(u)`` turns forces into whole NXT powers by error diffusion (``quantize``).
    """

    def __init__(self, planned, settings: FlightSettings) -> None:
        with single_threaded():  # small matrices: threads only wait for each other
            self._prepare(planned, settings)

    def _prepare(self, planned, settings: FlightSettings) -> None:
        self.settings, self.model = settings, planned.vehicle
        if settings.identified is not None:
            same_thrusters(self.model, settings.identified)
        self.estimator = settings.identified or self.model  # the vehicle the feedforward
        # drives along the plan, the Kalman filter predicts with and whose drift over a step
        # under the feedforward the disturbance observer expects
        self.plan = _RememberedPlan(planned.plan)  # the same sample times every flight
        self.dt = dt = 1.0 / settings.rate_hz
        self.steps = max(1, math.ceil(self.plan.duration * settings.rate_hz - 1e-9))
        self.t = np.arange(self.steps + 1) * dt
        self.predict_reach = settings.latency_s / dt + PREDICT_BEYOND_LATENCY  # steps
        mid = self.t[:-1] + 0.5 * dt
        self.allocator = allocator = Allocator(self.model)
        self.forces = self.plan.motion_forces(self.estimator)
        self.feedback_plan = None  # plan at the feedback samples, for the compiled loop
        self.step_plan = planned_samples(self.plan, self.forces, self.t)  # (sigma, pose,
        for part in self.step_plan:  # twist) at the steps t; read-only: results hold views
            part.setflags(write=False)
        sigma_mid, pose_mid, velocity_mid = planned_samples(self.plan, self.forces, mid)
        ff = allocate_rows(allocator, sigma_mid)
        self.feedforward = np.clip(ff, allocator.low, allocator.high)
        self.gain = self.observer = self.disturbance = None
        if settings.control == "lqr":
            a_all, b_all, g_all = linear_models(design_model(self.model), pose_mid[:, :3, :3],
                                                velocity_mid, dt)
            q_all = (horizontal_open_loop_costs(settings.weights, pose_mid[:, :3, :3])
                     if settings.feedback == "onboard" else None)
            self.gain = gains(a_all, b_all, settings.weights, q_all)
            drift = (plan_drift(self.estimator, allocator.matrix, self.feedforward,
                                *planned.plan.states(self.t), self.t, settings.rtol)
                     if settings.disturbance_gain else np.zeros((self.steps, 12)))
            dragging = self._dragging(sigma_mid, mid)
            self.models = (a_all, b_all, velocity_response_inverse(g_all), drift, dragging)
            self.filter_models = (a_all, b_all)
            if settings.identified is not None:  # the Kalman filter predicts with it
                self.filter_models = linear_models(design_model(settings.identified),
                                                   pose_mid[:, :3, :3], velocity_mid, dt)[:2]
        self.controller = self._controller()
        self._new_flight()

    def _dragging(self, sigma_mid: Array, mid: Array) -> Array:
        """a (K, 6): the model's acceleration M^-1 of the rotational drag in the feedforward
        at each step's middle ``mid`` (s; ``sigma_mid`` the plan's force there, N and N m):
        sigma less the same on the vehicle without rotational drag
        (:func:`geoauv.control.lqr.design_model`). The observer weights it over the interval
        its errors were seen at as it does the corrections (:func:`geoauv.core.laws.observe`):
        it is part of the command, late by the latency and the jitter as they are."""
        undragged = planned_samples(self.plan, self.plan.motion_forces(
            design_model(self.estimator)), mid)[0]
        return (sigma_mid - undragged) @ np.linalg.inv(self.model.metric).T

    def _controller(self) -> laws.Controller:
        """The control law as the kernels read it. An allocator with a null space of more
        than two dimensions has no kernel (:func:`geoauv.simulate.kernel_allocation`): its
        Controller has the limits alone and flies in the Python loop."""
        allocator = self.allocator
        alloc = kernel_allocation(allocator)
        self.compiled = alloc is not None
        n = self.feedforward.shape[1]
        if alloc is None:
            alloc = allocation(allocator.pinv, np.zeros((n, 0)), allocator.low, allocator.high)
        gain = np.zeros((1, n, 12)) if self.gain is None else self.gain
        inertial = np.zeros((1, 6))
        if self.gain is not None:  # M (xi_p(t_k+1) - xi_p(t_k)) / dt, per step; none when
            # the feedforward is the identified vehicle's (its inertia already in it)
            inertial = np.diff(self.step_plan[2], axis=0) / self.dt @ self.model.metric.T
            inertial *= float(self.settings.identified is None)
        return laws.Controller(LAWS[self.settings.control], kernel_array(self.feedforward),
                               kernel_array(gain), kernel_array(self.allocator.matrix),
                               kernel_array(self.model.metric), alloc,
                               self.settings.pd.values(), bool(self.settings.quantize),
                               curves(self.model.thrusters), kernel_array(inertial))

    def _new_flight(self) -> None:
        """The flight's own state: no command yet, a new filter and disturbance observer,
        no corrections applied, no carried quantisation error."""
        self.last: Array | None = None  # the thrust applied at step k_last
        self.k_last = 0
        self.carried = np.zeros(len(self.model.thrusters))
        self.corrections = np.full(self.feedforward.shape, np.nan)  # u_k - ff_k applied
        self.disturbance = None
        if self.gain is None:
            return
        a_all, b_all, response_inverse, drift, dragging = self.models
        onboard = self.settings.feedback == "onboard"
        if onboard:
            self.observer = ErrorObserver(*self.filter_models, self.settings.imu, self.dt,
                                          learn=self.settings.learn_inertia)
        if self.settings.disturbance_gain:
            axes = tuple(3 + i for i in self.observer.rates) if onboard else TRUTH_AXES
            identified = self.settings.identified
            given = (None if identified is None
                     else np.array(identified_excess(self.model, identified)))
            self.disturbance = DisturbanceObserver((a_all, b_all), response_inverse, axes,
                                                   self.settings.disturbance_gain, drift, given,
                                                   dragging, self.settings.jitter_s / self.dt)

    def fresh(self) -> Tracker:
        """A copy sharing the plan's feedforward, models and gains, with its own flight state
        (a new filter and disturbance observer, no last command, no carried quantisation
        error)."""
        twin = copy.copy(self)
        twin._new_flight()
        return twin

    def learnt(self) -> dict | None:
        """What LQR's disturbance observer and Kalman filter have learnt of the model error
        so far (:func:`learnt_summary`); None without the observer."""
        observer = self.disturbance
        if observer is None:
            return None
        filtered = None if self.observer is None else (self.observer.models,
                                                       self.observer.state)
        return learnt_summary(observer.models, observer.state, _given_from(self.settings),
                              filtered)

    def command(self, k: int, t_seen: float, pose: Array, twist: Array,
                measured: tuple[Array, float, Array, Array] | None = None) -> Array:
        """The thruster forces (N) of step k (:mod:`geoauv.core.laws`); with ``predict``
        the error seen at ``t_seen`` is carried to the step's time t_k, over at most
        ``predict_reach`` steps (the latency and PREDICT_BEYOND_LATENCY)."""
        if self.settings.control == "open":
            u = self.feedforward[k].copy()
            self._applied(k, u)
            return u
        plan_pose, plan_twist = self.plan.pose(t_seen), self.plan.body_velocity(t_seen)
        sigma = np.empty(6)
        if self.settings.control == "pd":
            mat_vec(self.allocator.matrix, self.feedforward[k], sigma)
            sigma += pd_force(self.model, self.settings.pd, plan_pose, plan_twist, pose, twist)
        else:
            e = (self._estimate(k, t_seen, measured) if self.observer is not None  # LQG
                 else tracking_error(plan_pose, plan_twist, pose, twist))
            observer = self.disturbance
            if observer is not None:
                if self.observer is not None:
                    laws.take_excess(observer.state, self.observer.state.excess,
                                     self.observer.models.learn)
                lag_steps = max(0.0, (self.t[min(k, self.steps)] - t_seen) / self.dt)
                observer.update(k, e, interval_correction(self.corrections, k, lag_steps,
                                                          observer.models.jitter), lag_steps)
                if self.settings.predict and k >= 1 and lag_steps > 1e-9:
                    e = laws.predicted_error(observer.models, observer.state,
                                             np.ascontiguousarray(e, dtype=float), k - 1,
                                             self.corrections[k - 1],
                                             min(lag_steps, self.predict_reach))
            laws.lqr_force(self.controller, k, e,
                           observer.state if observer else laws.disturbance_state(),
                           observer is not None, sigma)
        u = np.clip(bounded_thrust(self.allocator, sigma), self.allocator.low,
                    self.allocator.high)
        self._applied(k, u)
        return u

    def disturbance_models(self, jitter_s: float | None = None) -> laws.Disturbance:
        """The disturbance observer's models for the compiled loop (all six axes: truth
        feedback; gain 0: none), averaging its corrections over a flight's ``jitter_s`` (s,
        the largest lateness of a command; None: the tracker's own settings')."""
        if self.disturbance is None:
            n = self.feedforward.shape[1]
            return laws.Disturbance(np.zeros((1, 12, 12)), np.zeros((1, 12, n)),
                                    np.zeros((1, 6, 6)), np.zeros((1, 12)), np.ones(6), 0.0,
                                    np.zeros((1, 6)), 0.0)
        models = self.disturbance.models
        return models if jitter_s is None else models._replace(jitter=float(jitter_s) / self.dt)

    def _applied(self, k: int, u: Array) -> None:
        """Remember u (N) as the thrust of step k."""
        self.last, self.k_last = u, k
        self.corrections[k] = u - self.feedforward[k]

    def _estimate(self, k: int, t_seen: float, measured: tuple) -> Array:
        """The Kalman filter's error at t_seen: predicted over the steps since the last
        command (missed steps on a slow link: one prediction over them), corrected by the
        measurement less the acceleration the model expects under the last thrust. Behind
        a latency L the step predicted is the one the readings span, [t_{k-1} - L,
        t_k - L], under the thrust that acted over it (:func:`geoauv.core.laws.
        lagged_thrust`), as in the compiled loop."""
        observer, plan = self.observer, self.plan
        thrust = felt = self.last  # felt: acting when the readings were taken
        if self.last is not None and k > self.k_last:
            t0, t1, du = self.t[self.k_last], self.t[k], None
            lag_s = self.t[k] - t_seen
            if k == self.k_last + 1 and lag_s > 1e-9 and t0 >= lag_s - 1e-9:
                acting, shifted = np.empty(self.last.size), np.empty(self.last.size)
                jitter = self.disturbance.models.jitter if self.disturbance else 0.0
                if laws.lagged_thrust(kernel_array(self.feedforward), self.corrections, k,
                                      lag_s / self.dt, jitter, acting, shifted):
                    thrust, du, t0, t1 = acting, shifted, t0 - lag_s, t1 - lag_s
                    felt = np.empty(acting.size)
                    if not laws.acting_thrust(kernel_array(self.feedforward),
                                              self.corrections, k, lag_s / self.dt, jitter,
                                              felt):
                        felt = acting
            prior = _predicted(self.estimator, self.allocator.matrix, observer.error, thrust,
                               plan, t0, t1)
            learnt = (_responses(self.estimator, self.allocator.matrix, observer.error,
                                 thrust, plan, (t0, t1), prior)
                      if prior is not None and observer.models.learn.sum() > 0.0 else None)
            for j in range(self.k_last, k):
                last = j == k - 1 and learnt is not None
                observer.predict(j, self.last - self.feedforward[j] if du is None else du,
                                 prior if j == k - 1 else None,
                                 plan.body_velocity(self.t[j] if du is None else t0)[3:],
                                 *((learnt[:3], learnt[3:6], learnt[6:]) if last
                                   else (None, None, None)))
        plan_pose, plan_twist = plan.pose(t_seen), plan.body_velocity(t_seen)
        acceleration = None
        if thrust is not None:
            e = observer.error
            acceleration = own_acceleration(self.estimator, self.allocator.matrix, felt,
                                            plan_pose @ se3.exp(e[:6]), plan_twist + e[6:])
        return observer.correct(plan_pose, plan_twist, *measured[1:], acceleration).copy()

    def powers(self, u: Array) -> tuple[Array, Array]:
        """Whole NXT powers for the forces u (error carried to the next step) and the thrust
        (N) they give on the model's curves; the tracker remembers that thrust as applied."""
        powers = np.zeros(u.size, dtype=np.int64)
        delivered = np.array(u, dtype=float)
        quantise(self.controller.curves, delivered, self.carried, powers)
        self._applied(self.k_last, delivered)
        return powers, delivered


def checked_tracker(planned, settings: FlightSettings, vehicle: Vehicle,
                    beyond: Callable[[str], None] | None = None) -> Tracker:
    """The :class:`Tracker` of ``settings`` for ``planned`` (with ``settings.margin_gains``
    the scales :func:`margin_tracker` chooses), its latency checked on the ``vehicle`` flown
    at the telemetry's samples per command step: an InputError beyond the plan's delay
    margin (:func:`geoauv.control.margin.check_latency`), or, given ``beyond``, the
    refusal's line passed to it and the tracker returned (``--beyond-margin``: flown
    anyway). ``mission run``, ``plan`` and ``mission fly`` all make their tracker here."""
    tracker = (margin_tracker(planned, settings, vehicle) if settings.margin_gains
               else Tracker(planned, settings))
    sub = feedback_samples(settings.rate_hz)
    if beyond is None:
        check_latency(tracker, vehicle, settings.latency_s, sub)
    elif line := refusal(tracker, vehicle, settings.latency_s, sub)[1]:
        beyond(line)
    return tracker


SOFTENING = (1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0)  # what margin_tracker multiplies the LQR's
# attitude and rate scales by, stiffest first (4: 8 deg and 80 deg/s from the 2 and 20 of
# issue 28's table)


def margin_scales_line(scales: dict[str, float]) -> str:
    """The line that says the scales :func:`margin_tracker` chose (``Weights.scales()``),
    as ``mission run`` prints it and ``mission fly`` says it."""
    return (f"LQR scales from the delay margin: attitude {scales['attitude_deg']:g} deg, "
            f"rate {scales['rate_deg_s']:g} deg/s (the stiffest whose margin covers the "
            "latency and the jitter)")


def margin_tracker(planned, settings: FlightSettings, vehicle: Vehicle) -> Tracker:
    """The :class:`Tracker` of ``settings`` with the stiffest LQR whose delay margin on
    ``vehicle`` (:func:`geoauv.control.margin.covers`: the frozen loop of the delay margin,
    with the predictor and the jitter as the flight has them) covers the latency and the
    jitter: ``settings.weights``
    with its attitude and rate Bryson scales times the first of SOFTENING that does. The
    frozen loop takes the latest arrival as a fixed lateness, not the random switching
    between arrivals a link makes, hence the jitter counted once more. When none covers
    them, the given weights (the flight is then refused as without the choice,
    :func:`checked_tracker`). A design choice made before the flight from the margin; the
    latency itself stays the predictor's (``settings.predict``)."""
    from dataclasses import replace

    need = settings.latency_s + settings.jitter_s
    sub = feedback_samples(settings.rate_hz)
    w = settings.weights
    for factor in SOFTENING:
        weights = replace(w, attitude_deg=w.attitude_deg * factor,
                          rate_deg_s=w.rate_deg_s * factor)
        tracker = Tracker(planned, replace(settings, weights=weights))
        if covers(tracker, vehicle, sub, need):
            return tracker
    return Tracker(planned, settings)


def fly(planned, truth: Vehicle, settings: FlightSettings | None = None,
        tracker: Tracker | None = None) -> FlightResult:
    """Fly ``planned`` (a :class:`geoauv.runner.Planned`) on ``truth`` under ``settings``.

    ``tracker``: a Tracker of the same plan and settings, shared by many flights (the
    feedforward and gains do not depend on the truth). On the truth feedback the compiled
    loop flies (:func:`geoauv.core.loop.fly`: any control, quantised or not, latency,
    jitter, noise) and leaves the tracker as it was; with onboard feedback, or
    GEOAUV_REFERENCE=1, the Python loop below flies the same laws (:mod:`geoauv.core.laws`,
    through :meth:`Tracker.command`) on the Kalman filter's estimate or scipy's integrator,
    with the tracker's :meth:`Tracker.fresh` copy where it keeps a filter or quantisation
    state. Without a shared tracker, an LQR latency beyond the plan's delay margin on
    ``truth`` is warned of (:func:`geoauv.control.margin.warn_beyond_margin`) before the
    flight."""
    settings = settings or FlightSettings()
    model, plan = planned.vehicle, planned.plan
    if len(truth.thrusters) != len(model.thrusters):
        raise InputError(f"truth vehicle {truth.name}: {len(truth.thrusters)} thrusters, the "
                         f"plan's {model.name} has {len(model.thrusters)} (apply the same "
                         f"failed thrusters)")
    shared = tracker is not None
    if not shared:  # a shared tracker's latency was checked by whoever made it
        tracker = Tracker(planned, settings)
        warn_beyond_margin(tracker, truth, settings.latency_s, feedback_samples(settings.rate_hz))
    compiled = tracker.compiled and not reference_only()
    if shared and not compiled and (settings.feedback == "onboard" or settings.quantize):
        tracker = tracker.fresh()  # the Python loop changes a filter's or powers' state
    if not compiled and tracker.disturbance is not None and (
            settings.jitter_s != tracker.settings.jitter_s):  # a shared tracker's (robust)
        tracker = tracker.fresh() if shared else tracker
        tracker.disturbance.models = tracker.disturbance_models(settings.jitter_s)
    dt, steps, t, allocator = tracker.dt, tracker.steps, tracker.t, tracker.allocator
    sub = max(1, round(TELEMETRY_HZ * dt))  # samples per step
    lag = round(settings.latency_s * sub / dt)  # samples between measurement and command
    delays, wiggles = _delays(settings, steps, dt), _noise(settings, steps * sub + 1)
    draws = _sensor_draws(settings, steps * sub + 1)
    start = plan.motions[0].start
    y = np.concatenate((start[:3, 3], se3.matrix_to_quat(start[:3, :3]), np.zeros(6)))
    if compiled:
        if tracker.feedback_plan is None:  # once per tracker
            tracker.feedback_plan = feedback_plan(plan, tracker.forces, t, sub)
        flown = _fly_compiled(tracker, truth, y, loop.Schedule(t, dt, sub, delays),
                              loop.Feedback(*tracker.feedback_plan, wiggles, lag,
                                            _onboard(tracker, settings, y, draws),
                                            settings.predict), settings.jitter_s)
        if flown is not None:
            states, commands, delivered, saturated, powers, learnt = flown
            return _result(settings, truth, tracker,
                           _Flown(states, commands, delivered, saturated,
                                  powers if settings.quantize else None), learnt)
    feedback = _Feedback(settings, tracker.plan, y, wiggles, draws)
    truth_low, truth_high = truth.thrust_limits
    truth_curves = curves(truth.thrusters)
    truth_matrix = truth.thruster_matrix
    states = np.zeros((steps + 1, 13))
    states[0] = y
    commands = np.zeros_like(tracker.feedforward)
    delivered = np.zeros_like(commands)
    powers = np.zeros(commands.shape, dtype=int) if settings.quantize else None
    saturated = np.zeros(steps, dtype=bool)
    held = np.zeros(len(truth.thrusters))  # what arrives before the first command: nothing
    for k in range(steps):
        i = max(0, k * sub - lag)
        u = tracker.command(k, i * dt / sub, *feedback.seen[i],
                            feedback.measured[i] if feedback.measured else None)
        applied = u
        if powers is not None:
            powers[k], u = tracker.powers(u)
            applied = np.empty(u.size)
            powers_thrust(truth_curves, powers[k], applied)
        commands[k] = u
        saturated[k] = laws.deliver(u, applied, allocator.low, allocator.high, truth_low,
                                    truth_high, delivered[k])
        times = np.minimum(t[k] + dt * np.arange(1, sub + 1) / sub, t[k + 1])
        arrive = min(t[k] + delays[k], t[k + 1])  # jitter: held thrust until then
        early = int(np.searchsorted(times, arrive, side="right"))
        if arrive > t[k]:
            y = _hold(truth, truth_matrix, held, y, (t[k], arrive), times[:early],
                      settings.rtol, feedback)
        if arrive < t[k + 1]:
            y = _hold(truth, truth_matrix, delivered[k], y, (arrive, t[k + 1]), times[early:],
                      settings.rtol, feedback)
        held = delivered[k]
        states[k + 1] = y
    return _result(settings, truth, tracker,
                   _Flown(states, commands, delivered, saturated, powers), tracker.learnt())


def _onboard(tracker: Tracker, settings: FlightSettings, y0: Array,
             draws: Array) -> loop.Onboard:
    """The compiled loop's onboard feedback of one flight (``on`` False on the truth feedback
    or for the open loop, which reads nothing): the sensors (``settings.sensors``, the
    truth's) with the flight's ``draws``, a new estimate, and for LQR a new Kalman filter on
    the tracker's models."""
    on = settings.feedback == "onboard" and settings.control != "open"
    sensors = sensors_tuple(settings.imu, settings.sensors.model(None), _start_yaw(y0),
                            settings.sensors, draws if on else np.zeros((0, onboard.NOISE)))
    if tracker.observer is not None:
        models = tracker.observer.models
    else:
        n = tracker.feedforward.shape[1]
        models = kalman.Kalman(np.zeros((1, 12, 12)), np.zeros((1, 12, n)), (0.0, 0.0, 0.0),
                               tracker.dt, np.zeros((12, 12)), (0.0, 0.0, 0.0))
    return loop.Onboard(on, sensors, onboard.sensor_state(), models,
                        learning_state(models.learn),
                        of_vehicle(tracker.estimator))


def _fly_compiled(tracker: Tracker, truth: Vehicle, y: Array, schedule: loop.Schedule,
                  feedback: loop.Feedback, jitter_s: float) -> tuple[Array, ...] | None:
    """The flight in the compiled loop (:func:`geoauv.core.loop.fly`): (states, commands,
    delivered, saturated, powers), or None when an integration failed there (the Python loop, with
    scipy's error, then flies it). The disturbance observer averages over the flight's own
    ``jitter_s`` (a shared tracker's may differ: robust samples the jitter)."""
    low, high = truth.thrust_limits
    flown = loop.Truth(of_vehicle(truth), kernel_array(truth.thruster_matrix),
                       kernel_array(low), kernel_array(high), held(np.zeros(6)),
                       curves(truth.thrusters))
    rtol = float(tracker.settings.rtol)
    models = tracker.disturbance_models(jitter_s)
    observer = tracker.disturbance
    state = (laws.disturbance_state() if observer is None
             else laws.disturbance_state(observer.given, observer.mask))
    tol = flight_tolerance(rtol, feedback.onboard.on)
    *out, stopped = loop.fly(np.ascontiguousarray(y, dtype=float), schedule, feedback, flown,
                             tracker.controller, models, state, tol)
    filtered = (feedback.onboard.kalman, feedback.onboard.filter)
    return None if stopped else (*out, learnt_summary(models, state,
                                                      _given_from(tracker.settings),
                                                      filtered))


def flight_tolerance(rtol: float, onboard: bool) -> Tolerance:
    """The truth's integration in a flight: DOP853 at rtol, atol = rtol * 1e-3; on onboard
    feedback it steps to each zero of a twist component (``kinks``): the estimate's noise makes
    the commands, and so the rates, cross zero about once a step, where the drag's |x| x is not
    smooth and the error control otherwise rejects some 40 % of the steps (issue 25: 224,000
    right-hand sides against 122,000 on mission 3, and closer to a DOP853 at rtol 1e-13).
    The truth feedback keeps scipy's own steps (its flights reproduce bit for bit)."""
    return Tolerance(float(rtol), float(rtol) * 1e-3, bool(onboard))


def learnt_summary(models: laws.Disturbance, state: laws.DisturbanceState,
                   given_from: str = "",
                   filtered: tuple[kalman.Kalman, kalman.KalmanState] | None = None
                   ) -> dict | None:
    """What LQR's disturbance observer learnt of the model error by the flight's end, per
    body axis (surge, sway, heave, roll, pitch, yaw; ``axes``: those it estimates):
    ``excess`` c (the vehicle answers 1 + c times what the model predicts: the inertia the
    model has over the vehicle's, less one; on the other axes the c it was given, 0 unless
    ``given_from`` names where from: then ``given`` = {"from", "axes"}) and ``disturbance``
    d (m/s^2, rad/s^2; 0 off the axes estimated); None without the observer. ``filtered``
    (the Kalman filter's models and state at the end): where it learns the responsiveness
    (``learn_inertia``), ``filter`` = {"axes", "excess" c, "drag_share" s, "excess_sd"} of
    those axes (their ``excess`` above is that c)."""
    if models.gain <= 0.0:
        return None
    summary = {"axes": [int(a) for a in np.flatnonzero(models.mask)],
               "excess": [float(v) for v in state.excess],
               "disturbance": [float(v) for v in state.estimate],
               "drag_scale": [float(v) for v in state.drag_scale]}
    if given_from:
        summary["given"] = {"from": given_from,
                            "axes": [int(a) for a in np.flatnonzero(models.mask == 0.0)]}
    if filtered is not None:
        kal, fst = filtered
        axes = [int(i) for i in np.flatnonzero(kal.learn)]
        if axes:
            summary["filter"] = {"axes": [3 + i for i in axes],
                                 "excess": [float(fst.excess[i]) for i in axes],
                                 "drag_share": [float(fst.excess[3 + i]) for i in axes],
                                 "excess_sd": [float(np.sqrt(fst.p_cc[i, i])) for i in axes]}
    return summary


def _given_from(settings: FlightSettings) -> str:
    """Where the responsiveness off the observed axes came from ("": nowhere, 0)."""
    return "" if settings.identified is None else f"identified {settings.identified.name}"


class _Flown(NamedTuple):
    """What a flight flew: the truth's states (N + 1, 13), the commands, the thrust delivered
    (N, m; N), whether each step saturated (N,) and the whole powers (N, m; None unless
    quantised)."""

    states: Array
    commands: Array
    delivered: Array
    saturated: Array
    powers: Array | None


def _result(settings: FlightSettings, truth: Vehicle, tracker: Tracker, flown: _Flown,
            learnt: dict | None = None) -> FlightResult:
    """The FlightResult of the ``tracker``'s plan, cut at the first command step that ends
    above the surface (the model has no free surface: the flight stops there and says so);
    the final error is against the planned end either way."""
    t, feedforward, (_, plan_pose, plan_velocity) = (tracker.t, tracker.feedforward,
                                                     tracker.step_plan)
    states, commands, delivered, saturated, powers = flown
    horizontal_open_loop = settings.feedback == "onboard"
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
                        _error_dict(pos.max(), att.max(), depth.max()), surfaced,
                        delivered[rows], learnt)


def _predicted(model: Vehicle, matrix: Array, e: Array, u: Array, plan, t0: float,
               t1: float) -> Array | None:
    """The Kalman filter's prediction: the error at t1 of the state with error e at t0, flown
    by the model (thruster matrix ``matrix``) under u (N), the kernel the compiled loop runs
    (:func:`geoauv.core.kalman.propagate`, RK4); None when it declines (a diverged
    estimate)."""
    sigma, start, end = _step_inputs(matrix, u, plan, t0, t1)
    out = np.empty(12)
    ok = kalman.propagate(of_vehicle(model), sigma, np.ascontiguousarray(e, dtype=float), start,
                          end, float(t1 - t0), out)
    return out if ok else None


def _step_inputs(matrix: Array, u: Array, plan, t0: float,
                 t1: float) -> tuple[Array, tuple[Array, Array], tuple[Array, Array]]:
    """What the filter's kernels take of a step from t0 to t1 (s): the body force T u (N,
    N m) and the plan's (pose 4x4, body twist) at both ends, as kernel arrays."""
    sigma = np.empty(6)
    mat_vec(np.ascontiguousarray(matrix, dtype=float), np.ascontiguousarray(u, dtype=float),
            sigma)
    start = (np.ascontiguousarray(plan.pose(t0), dtype=float),
             np.ascontiguousarray(plan.body_velocity(t0), dtype=float))
    end = (np.ascontiguousarray(plan.pose(t1), dtype=float),
           np.ascontiguousarray(plan.body_velocity(t1), dtype=float))
    return sigma, start, end


def _responses(model: Vehicle, matrix: Array, e: Array, u: Array, plan,
               span: tuple[float, float], prior: Array) -> Array:
    """The regressors (w, v, u) (9, rad/s) of the filter's learnt responsiveness and drag
    share over ``span`` = (t0, t1) from the error e under u (N): the model's flight without
    its rotational drag against ``prior``, its flight with it, and the plan's drag
    (:func:`geoauv.core.kalman.responses`), the kernel the compiled loop runs; zero where
    that flight declines."""
    t0, t1 = span
    sigma, start, end = _step_inputs(matrix, u, plan, t0, t1)
    out = np.zeros(9)
    kalman.responses(of_vehicle(model), sigma, np.ascontiguousarray(e, dtype=float), start,
                     end, float(t1 - t0), np.ascontiguousarray(prior, dtype=float), out)
    return out


def _flown_error(model: Vehicle, matrix: Array, u: Array, start: tuple[Array, Array],
                 end: tuple[Array, Array], span: tuple[float, float],
                 rtol: float) -> Array | None:
    """The error (12,) against the planned ``end`` (pose g1 4x4, body twist xi1) at t1 of the
    ``start`` state (g0, xi0) at t0 (``span`` = (t0, t1)) flown by the model (thruster matrix
    ``matrix``) under u (N); None when that state is not finite."""
    (g0, xi0), (g1, xi1) = start, end
    y = np.concatenate((g0[:3, 3], se3.matrix_to_quat(g0[:3, :3]), xi0))
    if not np.all(np.isfinite(y)):
        return None
    y = integrate(model, held_force(matrix, u), y, span, [span[1]], relative(rtol)).state()
    return tracking_error(g1, xi1, _pose(y), y[7:])


def plan_drift(model: Vehicle, matrix: Array, feedforward: Array, poses: Array,
               twists: Array, t: Array, rtol: float) -> Array:
    """The error (N, 12) that the model (thruster matrix ``matrix``) reaches at t_{k+1} from
    the plan's state at t_k under the step's held feedforward: the plan's poses (N + 1, 4, 4)
    and body twists (N + 1, 6) at the steps t, flown from no error (:func:`_flown_error`):
    what the plan itself does over a step that the error model does not know (the
    step in which a segment switches holds the new segment's thrust from its start, a spike
    of a step; the disturbance observer takes it out of its residual)."""
    return np.array([_flown_error(model, matrix, u, (poses[k], twists[k]),
                                  (poses[k + 1], twists[k + 1]), (t[k], t[k + 1]), rtol)
                     for k, u in enumerate(feedforward)])
