"""Integration of the full 6-DOF dynamics under thruster forces (the proof of every plan).

State y = (r, q, xi): inertial position r (m, s3 down), unit quaternion q = (w, x, y, z) of
the body-to-inertial rotation, body twist xi = (nu, Omega). Attitude lives on SO(3) through
the quaternion, never on Euler angles. The right-hand side is the coordinate form (2.2) of
:mod:`geoauv.dynamics`, unrolled into scalar arithmetic so that one evaluation allocates no
6x6 matrix; ``tests/test_simulate.py`` checks it against both forms of the dynamics.
"""

from __future__ import annotations

import csv
import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from geoauv import se3
from geoauv import simulate_core as core
from geoauv.allocation import Allocator
from geoauv.errors import InputError
from geoauv.motion import MotionForce, Plan
from geoauv.ranges import DURATION_S, MAX_SAMPLES, POSITION_M, RTOL, SAMPLE_RATE_HZ, SPEED, Range
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]
ThrustInput = Callable[[float], ArrayLike] | ArrayLike | tuple[ArrayLike, ArrayLike]

SURFACE_TOLERANCE_M = -core.SURFACE_Z  # the surface is reached 1 um above z = 0
TRAJECTORY_COLUMNS = (
    "t", "x", "y", "z", "phi", "theta", "psi",
    "nu_1", "nu_2", "nu_3", "omega_1", "omega_2", "omega_3",
)


@dataclass(frozen=True)
class SimulationResult:
    """Sampled trajectory: t (s), position (m), quaternion, body twist xi = (nu, Omega)."""

    t: Array
    position: Array
    quaternion: Array
    body_velocity: Array
    surfaced: bool = False  # the run ended early: the vehicle reached the surface

    @cached_property
    def rotation(self) -> Array:
        """Body-to-inertial rotation matrices, shape (N, 3, 3)."""
        return np.array([se3.quat_to_matrix(q) for q in self.quaternion])

    @cached_property
    def euler(self) -> Array:
        """zyx Euler angles (phi, theta, psi) in rad, shape (N, 3)."""
        return np.array([se3.matrix_to_euler(r) for r in self.rotation])

    @property
    def inertial_velocity(self) -> Array:
        """(R nu, R Omega): linear (m/s) and angular (rad/s) velocity in inertial axes."""
        rot = self.rotation
        lin = np.einsum("nij,nj->ni", rot, self.body_velocity[:, :3])
        ang = np.einsum("nij,nj->ni", rot, self.body_velocity[:, 3:])
        return np.hstack((lin, ang))

    def table(self) -> Array:
        """Rows in the order of :data:`TRAJECTORY_COLUMNS`."""
        return np.column_stack((self.t, self.position, self.euler, self.body_velocity))

    def write_csv(self, path: str | Path, prefix: str = "") -> None:
        """Write ``trajectory.csv``: the columns of :data:`TRAJECTORY_COLUMNS`, angles in rad."""
        write_table(path, [prefix + c if c != "t" else c for c in TRAJECTORY_COLUMNS], self.table())

    def state(self, k: int = -1) -> Array:
        """The state vector (r, q, xi) at sample k, to continue an integration from."""
        return np.concatenate((self.position[k], self.quaternion[k], self.body_velocity[k]))

    def final_pose(self) -> dict[str, list[float]]:
        """Final position (m) and Euler angles (deg) as plain lists."""
        return {
            "position": [float(v) for v in self.position[-1]],
            "euler_deg": [float(v) for v in np.degrees(self.euler[-1])],
        }


def write_table(path: str | Path, header: list[str], rows: ArrayLike) -> None:
    """Write a numeric table as CSV with a header row (full double precision)."""
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows([repr(float(v)) for v in row] for row in np.asarray(rows))


class Forcing:
    """sigma(t) (N, N m) as a Python callable, plus its description for the compiled core.

    ``kind`` and the arrays are those of :mod:`geoauv.simulate_core` (0 constant, 1 table,
    2 planned motion); ``kind = None`` marks a forcing only Python can evaluate.
    """

    def __init__(self, function: Callable[[float], ArrayLike], kind: int | None = None,
                 fp: ArrayLike = (), tab: ArrayLike | None = None,
                 pieces: tuple[Array, Array] | None = None) -> None:
        self.function, self.kind = function, kind
        self.fp = np.ascontiguousarray(fp, dtype=float)
        self.tab = np.zeros((2, 7)) if tab is None else np.ascontiguousarray(tab, dtype=float)
        self.pieces = pieces or (np.array([0.0, 1.0]), np.zeros((1, 6)))

    def __call__(self, t: float) -> ArrayLike:
        return self.function(t)

    @property
    def compiled(self) -> bool:
        return self.kind is not None and not core.reference_only()


def thrust_function(vehicle: Vehicle, thrust: ThrustInput) -> Forcing:
    """Generalized force sigma(t) = T u(t) from a callable u(t), a constant u, or a table.

    A table is ``(times, u_rows)``: u is interpolated linearly and held at its end values.
    """
    tm = vehicle.thruster_matrix
    n = tm.shape[1]
    if callable(thrust):
        return Forcing(lambda t: tm @ np.asarray(thrust(t), dtype=float))
    if isinstance(thrust, tuple):
        times, rows = np.asarray(thrust[0], float), np.atleast_2d(np.asarray(thrust[1], float))
        if rows.shape != (times.size, n) or np.any(np.diff(times) <= 0):
            raise InputError(
                f"thrust table: expected strictly increasing times and {n} thrusts per row, "
                f"got {times.size} times and rows of shape {rows.shape}"
            )
        sigmas = rows @ tm.T
        if times.size == 1:
            return Forcing(lambda t: sigmas[0], 0, fp=sigmas[0])
        return Forcing(lambda t: np.array([np.interp(t, times, sigmas[:, k]) for k in range(6)]),
                       1, tab=np.column_stack((times, sigmas)))
    u = np.asarray(thrust, dtype=float)
    if u.shape != (n,):
        raise InputError(f"thrust: expected {n} thruster forces (N), got {u.size}")
    return held_force(tm, u)


def held_force(matrix: Array, u: Array) -> Forcing:
    """The constant sigma = T u (N, N m) of thruster forces u (N) held, T = ``matrix``."""
    sigma = tuple((matrix @ u).tolist())
    return Forcing(lambda t: sigma, 0, fp=sigma)


def make_rhs(vehicle: Vehicle, sigma_of_t: Callable[[float], Array]) -> Callable:
    """dy/dt for y = (r, q, xi) under sigma(t): eq. (2.2) and the kinematics on SE(3).

    Written in Python floats (one ``tolist`` per call): numpy scalar arithmetic on 3-vectors
    costs more than the arithmetic itself.
    """
    m = np.array(vehicle.metric)
    m_inv = np.linalg.inv(m)
    d1, d2, d3, d4, d5, d6 = (float(v) for v in vehicle.drag)
    wb = vehicle.weight - vehicle.buoyancy
    # Moment arm sums r_G W - r_B B of the restoring couple.
    mx, my, mz = (vehicle.weight * g - vehicle.buoyancy * b
                  for g, b in zip(vehicle.center_of_gravity, vehicle.center_of_buoyancy,
                                  strict=True))

    def rhs(t: float, y: Array) -> list[float]:
        _, _, _, qw, qx, qy, qz, v1, v2, v3, w1, w2, w3 = y.tolist()
        s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
        k0 = s * (qx * qz - qw * qy)  # third row of R: s3 (down) in body axes
        k1 = s * (qy * qz + qw * qx)
        k2 = 1.0 - s * (qx * qx + qy * qy)
        p1, p2, p3, h1, h2, h3 = (m @ y[7:]).tolist()
        s1, s2, s3, s4, s5, s6 = sigma_of_t(t)
        force = np.array((
            s1 + p2 * w3 - p3 * w2 - d1 * abs(v1) * v1 + wb * k0,
            s2 + p3 * w1 - p1 * w3 - d2 * abs(v2) * v2 + wb * k1,
            s3 + p1 * w2 - p2 * w1 - d3 * abs(v3) * v3 + wb * k2,
            s4 + p2 * v3 - p3 * v2 + h2 * w3 - h3 * w2 - d4 * abs(w1) * w1 + my * k2 - mz * k1,
            s5 + p3 * v1 - p1 * v3 + h3 * w1 - h1 * w3 - d5 * abs(w2) * w2 + mz * k0 - mx * k2,
            s6 + p1 * v2 - p2 * v1 + h1 * w2 - h2 * w1 - d6 * abs(w3) * w3 + mx * k1 - my * k0,
        ))
        return [
            (1.0 - s * (qy * qy + qz * qz)) * v1 + s * (qx * qy - qw * qz) * v2
            + s * (qx * qz + qw * qy) * v3,
            s * (qx * qy + qw * qz) * v1 + (1.0 - s * (qx * qx + qz * qz)) * v2
            + s * (qy * qz - qw * qx) * v3,
            k0 * v1 + k1 * v2 + k2 * v3,
            0.5 * (-qx * w1 - qy * w2 - qz * w3),
            0.5 * (qw * w1 + qy * w3 - qz * w2),
            0.5 * (qw * w2 + qz * w1 - qx * w3),
            0.5 * (qw * w3 + qx * w2 - qy * w1),
            *(m_inv @ force).tolist(),
        ]

    return rhs


def simulate(
    vehicle: Vehicle,
    thrust: ThrustInput,
    duration: float,
    start_position: ArrayLike = (0.0, 0.0, 0.0),
    start_euler: ArrayLike = (0.0, 0.0, 0.0),
    start_velocity: ArrayLike = (0.0,) * 6,
    rtol: float = 1e-9,
    atol: float | None = None,
    sample_rate: float = 10.0,
    t_eval: ArrayLike | None = None,
    stop_at_surface: bool = True,
) -> SimulationResult:
    """Integrate the full dynamics from a pose (m, rad zyx) and body twist for ``duration`` s.

    Uses the adaptive 8th-order Dormand-Prince method (DOP853) with relative tolerance
    ``rtol`` and absolute tolerance ``atol`` (default rtol * 1e-3). Samples at
    ``sample_rate`` Hz, or at the times ``t_eval``, from the integrator's dense output.
    By default (``stop_at_surface``) the run ends when the centre of gravity reaches the
    surface, depth z = 0 (within :data:`SURFACE_TOLERANCE_M`), and the result says so
    (``surfaced``): the model has no free surface, so above it buoyancy would still act.
    A start above the surface is refused; ``stop_at_surface=False`` goes on regardless.
    """
    check_run(duration, rtol, sample_rate)
    start_position = _checked("start_position", start_position, 3, POSITION_M)
    start_euler = _checked("start_euler", start_euler, 3, Range("rad", -2 * math.pi,
                                                                2 * math.pi))
    start_velocity = _checked("start_velocity", start_velocity, 6, SPEED)
    if stop_at_surface and start_position[2] < -SURFACE_TOLERANCE_M:
        raise InputError(f"start_position z = {start_position[2]:g} m is above the surface: "
                         "expected z >= 0 (z points down; the model has no free surface)")
    q0 = se3.euler_to_quat(start_euler)
    y0 = np.concatenate((np.asarray(start_position, float), q0, np.asarray(start_velocity, float)))
    if t_eval is None:
        count = max(2, int(math.floor(duration * sample_rate + 1e-9)) + 1)
        t_eval = np.linspace(0.0, duration, count)
    return integrate(vehicle, thrust_function(vehicle, thrust), y0, 0.0, duration, t_eval,
                     rtol, rtol * 1e-3 if atol is None else atol, stop_at_surface)


def integrate(vehicle: Vehicle, sigma_of_t: Callable[[float], ArrayLike], y0: ArrayLike,
              t0: float, t1: float, t_eval: ArrayLike, rtol: float, atol: float,
              stop_at_surface: bool = False) -> SimulationResult:
    """Integrate y = (r, q, xi) from y0 at t0 to t1 under sigma(t) (DOP853), sampled at t_eval.

    A :class:`Forcing` the compiled core understands runs there (:func:`geoauv.simulate_core.
    dop853`, the same method as scipy's to round-off); any other callable, or
    GEOAUV_REFERENCE=1, runs the Python reference through :func:`scipy.integrate.solve_ivp`.
    """
    y0, t_eval = np.asarray(y0, dtype=float), np.asarray(t_eval, dtype=float)
    if isinstance(sigma_of_t, Forcing) and sigma_of_t.compiled:
        result = _integrate_compiled(vehicle, sigma_of_t, y0, t0, t1, t_eval, rtol, atol,
                                     stop_at_surface)
        if result is not None:
            return result
    rhs = make_rhs(vehicle, sigma_of_t)
    sol = solve_ivp(rhs, (t0, t1), y0, method="DOP853", rtol=rtol,
                    atol=atol, t_eval=t_eval, events=_surface_event if stop_at_surface else None)
    if not sol.success:  # sol.t is empty when it failed before the first sample
        where = f"at t = {sol.t[-1]:.6g} s" if len(sol.t) else f"after t = {t0:.6g} s"
        raise InputError(f"simulation failed {where}: {sol.message}")
    t, y = sol.t, sol.y.T
    surfaced = bool(stop_at_surface and sol.t_events[0].size)
    if surfaced and (t.size == 0 or sol.t_events[0][0] > t[-1]):
        t = np.append(t, sol.t_events[0][0])
        y = np.vstack((y, sol.y_events[0][0]))
    return _result(t, y, surfaced)


def planned_forcing(force: MotionForce, allocator: Allocator, t0: float,
                    truth: Vehicle | None = None) -> Forcing:
    """sigma(t) of the thrusters flying a planned motion from mission time t0: the planning
    vehicle's bounded allocation u of the motion's force, applied by the ``truth`` vehicle's
    thrusters (by default the planning vehicle's own)."""
    truth_matrix = (truth or force.vehicle).thruster_matrix

    def reference(t: float) -> list[float]:
        return (truth_matrix @ allocator.bounded(force(t - t0))[0]).tolist()

    fp = None
    if force.pieces is not None:
        fp = core.pack_allocation(force.packed, allocator.pinv, allocator.null, allocator.low,
                                  allocator.high, truth_matrix, t0)
    if fp is None:
        return Forcing(reference)
    return Forcing(reference, 2, fp=fp, pieces=force.pieces)


def feedback_plan(plan: Plan, forces: list[MotionForce], t: Array, sub: int
                  ) -> tuple[Array, Array]:
    """The plan's pose and twist at the feedback samples, ``sub`` a command step of ``t``."""
    dt = float(t[1] - t[0])
    _, pose, twist = planned_samples(plan, forces, np.arange((t.size - 1) * sub + 1) * dt / sub)
    return pose, twist


def fly_steps(model: Vehicle, truth: Vehicle, allocator: Allocator, y0: Array, t: Array,
              feedforward: Array, seen_plan: tuple[Array, Array], gain: Array | None,
              rtol: float, saturation: float, sub: int, lag: int,
              delays: Array | None = None, wiggles: Array | None = None,
              disturbance: tuple[Array, Array, Array, Array, float] | None = None
              ) -> tuple[Array, Array, Array, Array] | None:
    """The command-rate loop of :func:`geoauv.control.flight.fly` on the truth feedback, in the
    compiled core (:func:`geoauv.simulate_core.closed_loop`): (states, commands, delivered,
    saturated), or None when the core cannot fly it (GEOAUV_REFERENCE=1, a null space of more
    than one dimension, or a step it hands back) and the Python loop must. ``sub`` feedback
    samples a step (``seen_plan``: :func:`feedback_plan`), the error read ``lag`` samples
    late; ``delays`` (s, one a step) the jitter of the commands' arrival, ``wiggles`` (one row
    (v, w) a sample) the noise of the feedback pose; the truth's thrusters deliver up to their
    own limits. ``disturbance``: (Ad, Bd, G^-1, drift, gain) of the disturbance observer
    (:mod:`geoauv.control.disturbance`, all six axes; None: none)."""
    if core.reference_only():
        return None
    n = len(model.thrusters)
    alloc = packed_allocation(allocator)
    if alloc is None:
        return None
    dt = float(t[1] - t[0])
    steps = len(feedforward)
    seen_pose, seen_twist = seen_plan  # feedback_plan()
    use_gain = gain is not None
    gain = np.zeros((steps, n, 12)) if gain is None else gain
    truth_low, truth_high = truth.thrust_limits
    delays = np.zeros(steps) if delays is None else delays
    wiggles = np.zeros((0, 6)) if wiggles is None else wiggles
    if disturbance is None or not use_gain:
        disturbance = (np.zeros((1, 12, 12)), np.zeros((1, 12, n)), np.zeros((1, 6, 6)),
                       np.zeros((1, 12)), 0.0)
    dob_ad, dob_bd, dob_inverse, dob_drift, dob_gain = disturbance
    *out, stopped = core.closed_loop(
        np.ascontiguousarray(y0, dtype=float), np.ascontiguousarray(t, dtype=float), dt,
        int(sub), int(lag), np.ascontiguousarray(feedforward, dtype=float), seen_pose,
        seen_twist, np.ascontiguousarray(gain, dtype=float), use_gain, alloc,
        np.ascontiguousarray(model.thruster_matrix),
        np.ascontiguousarray(truth.thruster_matrix), np.ascontiguousarray(truth_low, float),
        np.ascontiguousarray(truth_high, float), packed_vehicle(truth), float(rtol),
        float(rtol) * 1e-3, float(saturation), np.ascontiguousarray(delays, dtype=float),
        np.ascontiguousarray(wiggles, dtype=float), np.ascontiguousarray(dob_ad, dtype=float),
        np.ascontiguousarray(dob_bd, dtype=float), np.ascontiguousarray(dob_inverse, dtype=float),
        np.ascontiguousarray(dob_drift, dtype=float), np.ascontiguousarray(model.metric, float),
        float(dob_gain))
    return None if stopped else tuple(out)


_PACKED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def packed_allocation(allocator: Allocator) -> Array | None:
    """The allocator as the compiled core reads it (once per allocator); None when its null
    space has more than one dimension."""
    if allocator not in _PACKED:
        n = allocator.matrix.shape[1]
        _PACKED[allocator] = core.pack_allocation(
            np.zeros(core.MOTION_HEADER), allocator.pinv, allocator.null, allocator.low,
            allocator.high, np.zeros((6, n)), 0.0)
    return _PACKED[allocator]


def bounded_thrust(allocator: Allocator, sigma: Array) -> Array:
    """``allocator.bounded(sigma)[0]``, in the compiled core where it can (a null space of at
    most one dimension; out of the limits its exact least violation instead of scipy's
    linear program: the same optimum, :func:`geoauv.simulate_core.least_violation`); the
    reference with GEOAUV_REFERENCE=1."""
    alloc = None if core.reference_only() else packed_allocation(allocator)
    if alloc is None:
        return allocator.bounded(sigma)[0]
    u = np.empty(allocator.matrix.shape[1])
    if not core.allocate(np.ascontiguousarray(sigma, dtype=float), alloc, u) \
            and alloc[core.F_HASNULL] != 0.0:
        core.least_violation(alloc, u)
    return u


def planned_samples(plan: Plan, forces: list, times: Array) -> tuple[Array, Array, Array]:
    """Planned sigma (N, N m), 4x4 pose and body twist at mission times, motion by motion."""
    sigma, poses, velocity = np.empty((times.size, 6)), np.empty((times.size, 4, 4)), \
        np.empty((times.size, 6))
    starts = plan.start_times  # Plan.locate of every time at once
    index = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(starts) - 1)
    for k, (force, t0) in enumerate(zip(forces, plan.start_times, strict=True)):
        rows = index == k
        local = np.minimum(times[rows] - t0, plan.motions[k].duration)
        sigma[rows], poses[rows] = force.at(local)
        velocity[rows] = plan.motions[k].body_velocity(local)
    return sigma, poses, velocity


def allocate_rows(allocator: Allocator, sigma: Array) -> Array:
    """Bounded allocation of each row of sigma (the pseudo-inverse where it is in limits)."""
    thrust = sigma @ allocator.pinv.T
    inside = np.all((thrust >= allocator.low - 1e-12) & (thrust <= allocator.high + 1e-12),
                    axis=1)
    for k in np.flatnonzero(~inside):
        thrust[k] = allocator.bounded(sigma[k])[0]
    return thrust


def packed_vehicle(vehicle: Vehicle) -> Array:
    """The vehicle as the compiled core reads it (:func:`geoauv.simulate_core.pack_vehicle`)."""
    return core.pack_vehicle(vehicle.metric, vehicle.drag, vehicle.weight, vehicle.buoyancy,
                             vehicle.center_of_gravity, vehicle.center_of_buoyancy)


def _integrate_compiled(vehicle: Vehicle, forcing: Forcing, y0: Array, t0: float, t1: float,
                        t_eval: Array, rtol: float, atol: float,
                        stop_at_surface: bool) -> SimulationResult | None:
    """The compiled DOP853; None when the planned force left the allocation's limits (the
    reference path, which handles that case, then runs)."""
    breaks, coefs = forcing.pieces
    ys, count, status, t_event, y_event, _ = core.dop853(
        y0, float(t0), float(t1), t_eval, float(rtol), float(atol), bool(stop_at_surface),
        packed_vehicle(vehicle), forcing.kind, forcing.fp, breaks, coefs, forcing.tab)
    if status == core.NOT_ALLOCATABLE:
        return None
    if status == core.STEP_TOO_SMALL:
        raise InputError(f"simulation stopped at t = {t_event:.6g} s: the step size collapsed "
                         f"(below the spacing of numbers, or more than "
                         f"{core.STEP_BUDGET + core.STEP_BUDGET_PER_S * (t1 - t0):.0f} steps "
                         f"for {t1 - t0:.6g} s): expected a vehicle whose dynamics are not so "
                         "stiff (metric G against drag) and forces that stay finite")
    t, y = t_eval[:count], ys[:count]
    if status == core.EVENT:
        t, y = np.append(t, t_event), np.vstack((y, y_event))
    return _result(t, y, status == core.EVENT)


def _result(t: Array, y: Array, surfaced: bool = False) -> SimulationResult:
    quats = y[:, 3:7] / np.linalg.norm(y[:, 3:7], axis=1, keepdims=True)
    return SimulationResult(t=t, position=y[:, :3], quaternion=quats, body_velocity=y[:, 7:],
                            surfaced=surfaced)


def _surface_event(t: float, y: Array) -> float:
    """Zero when the depth z of the centre of gravity crosses the surface going up."""
    return y[2] + SURFACE_TOLERANCE_M


_surface_event.terminal = True  # type: ignore[attr-defined]
_surface_event.direction = -1.0  # type: ignore[attr-defined]


def check_run(duration: float, rtol: float, sample_rate: float,
              durations: Range = DURATION_S) -> None:
    """The run's length (inside ``durations``), tolerance and sampling, each in range, and at
    most :data:`~geoauv.ranges.MAX_SAMPLES` output samples (refused up front, not after an
    hour)."""
    for what, value, rng in (("duration", duration, durations), ("rtol", rtol, RTOL),
                             ("sample rate", sample_rate, SAMPLE_RATE_HZ)):
        if not rng.ok(value):
            raise InputError(f"{what} = {value}: expected {rng.expected()}")
    if duration * sample_rate > MAX_SAMPLES:
        raise InputError(f"duration {duration:g} s at sample rate {sample_rate:g} Hz = "
                         f"{duration * sample_rate:.3g} samples: expected at most "
                         f"{MAX_SAMPLES:g} (lower the sample rate)")


def _checked(what: str, values: ArrayLike, size: int, rng: Range) -> Array:
    array = np.asarray(values, dtype=float)
    if array.shape != (size,) or not rng.all_ok(array.tolist()):
        raise InputError(f"{what} = {array.tolist()}: expected {rng.expected(size)}")
    return array
