"""Integration of the full 6-DOF dynamics under thruster forces (the proof of every plan).

State y = (r, q, xi): inertial position r (m, s3 down), unit quaternion q = (w, x, y, z) of
the body-to-inertial rotation, body twist xi = (nu, Omega). Attitude lives on SO(3) through
the quaternion, never on Euler angles. The right-hand side is the one of the compiled core,
:func:`geoauv.core.rigid_body.dynamics` (eq. 2.2); ``tests/test_simulate.py`` checks it
against the geometric form (2.6) of :mod:`geoauv.dynamics`.
"""

from __future__ import annotations

import csv
import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import DOP853, solve_ivp
from scipy.optimize import brentq

from geoauv import se3
from geoauv.allocation import Allocator
from geoauv.core import forcing as kernel_forcing
from geoauv.core import lie, reference_only
from geoauv.core.allocation import Allocation, allocation, bounded
from geoauv.core.integrator import (
    EVENT,
    NOT_ALLOCATABLE,
    STEP_BUDGET,
    STEP_BUDGET_PER_S,
    STEP_TOO_SMALL,
    SURFACE_Z,
    Tolerance,
    dop853,
)
from geoauv.core.rigid_body import ABS, branch_dynamics, of_vehicle
from geoauv.errors import InputError
from geoauv.motion import MotionForce, Plan
from geoauv.ranges import DURATION_S, MAX_SAMPLES, POSITION_M, RTOL, SAMPLE_RATE_HZ, SPEED, Range
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]
ThrustInput = Callable[[float], ArrayLike] | ArrayLike | tuple[ArrayLike, ArrayLike]

SURFACE_TOLERANCE_M = -SURFACE_Z  # the surface is reached 1 um above z = 0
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
        return lie.quat_matrices(np.ascontiguousarray(self.quaternion, dtype=float))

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
    """sigma(t) (N, N m) as a Python callable, plus the same forcing for the compiled core
    (``kernel``, a :class:`geoauv.core.forcing.Forcing`; None: only Python can evaluate it).
    """

    def __init__(self, function: Callable[[float], ArrayLike],
                 kernel: kernel_forcing.Forcing | None = None) -> None:
        self.function, self.kernel = function, kernel

    def __call__(self, t: float) -> ArrayLike:
        return self.function(t)

    @property
    def compiled(self) -> bool:
        return self.kernel is not None and not reference_only()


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
            return Forcing(lambda t: sigmas[0], kernel_forcing.held(sigmas[0]))
        return Forcing(lambda t: np.array([np.interp(t, times, sigmas[:, k]) for k in range(6)]),
                       kernel_forcing.tabled(np.column_stack((times, sigmas))))
    u = np.asarray(thrust, dtype=float)
    if u.shape != (n,):
        raise InputError(f"thrust: expected {n} thruster forces (N), got {u.size}")
    return held_force(tm, u)


def held_force(matrix: Array, u: Array) -> Forcing:
    """The constant sigma = T u (N, N m) of thruster forces u (N) held, T = ``matrix``."""
    sigma = tuple((matrix @ u).tolist())
    return Forcing(lambda t: sigma, kernel_forcing.held(sigma))


def make_rhs(vehicle: Vehicle, sigma_of_t: Callable[[float], ArrayLike],
             branch: Array = ABS) -> Callable:
    """dy/dt for y = (r, q, xi) under sigma(t): eq. (2.2) and the kinematics on SE(3), by
    :func:`geoauv.core.rigid_body.dynamics` (the drag on ``branch``, read at each call:
    :func:`geoauv.core.rigid_body.drag`; by default |x| itself)."""
    b = of_vehicle(vehicle)

    def rhs(t: float, y: Array) -> Array:
        out = np.empty(13)
        branch_dynamics(np.ascontiguousarray(y, dtype=float), b,
                        np.ascontiguousarray(sigma_of_t(t), dtype=float), branch, out)
        return out

    return rhs


class Start(NamedTuple):
    """Where a simulation starts: position (m, z down), Euler angles (rad, zyx) and body twist
    (m/s, rad/s)."""

    position: ArrayLike = (0.0, 0.0, 0.0)
    euler: ArrayLike = (0.0, 0.0, 0.0)
    velocity: ArrayLike = (0.0,) * 6


def simulate(vehicle: Vehicle, thrust: ThrustInput, duration: float, start: Start | None = None,
             tol: Tolerance | None = None, sample_rate: float = 10.0,
             t_eval: ArrayLike | None = None, stop_at_surface: bool = True
             ) -> SimulationResult:
    """Integrate the full dynamics from ``start`` (:class:`Start`; default at rest at the
    origin, level) for ``duration`` s.

    Uses the adaptive 8th-order Dormand-Prince method (DOP853) with the tolerance ``tol``
    (default rtol 1e-9, atol 1e-12: :func:`relative`). Samples at ``sample_rate`` Hz, or at
    the times ``t_eval``, from the integrator's dense output.
    By default (``stop_at_surface``) the run ends when the centre of gravity reaches the
    surface, depth z = 0 (within :data:`SURFACE_TOLERANCE_M`), and the result says so
    (``surfaced``): the model has no free surface, so above it buoyancy would still act.
    A start above the surface is refused; ``stop_at_surface=False`` goes on regardless.
    """
    start, tol = start or Start(), tol or relative(1e-9)
    if not isinstance(start, Start):  # the positions and angles of the earlier signature
        raise InputError(f"expected a Start(position, euler, velocity), not {start!r}",
                         field="start", value=type(start).__name__)
    check_run(duration, tol.rtol, sample_rate)
    start_position = _checked("start.position", start.position, 3, POSITION_M)
    start_euler = _checked("start.euler", start.euler, 3, Range("rad", -2 * math.pi,
                                                                2 * math.pi))
    start_velocity = _checked("start.velocity", start.velocity, 6, SPEED)
    if stop_at_surface and start_position[2] < -SURFACE_TOLERANCE_M:
        raise InputError(f"start.position z = {start_position[2]:g} m is above the surface: "
                         "expected z >= 0 (z points down; the model has no free surface)")
    q0 = se3.euler_to_quat(start_euler)
    y0 = np.concatenate((np.asarray(start_position, float), q0, np.asarray(start_velocity, float)))
    if t_eval is None:
        count = max(2, int(math.floor(duration * sample_rate + 1e-9)) + 1)
        t_eval = np.linspace(0.0, duration, count)
    return integrate(vehicle, thrust_function(vehicle, thrust), y0, (0.0, duration), t_eval,
                     tol, stop_at_surface)


def relative(rtol: float) -> Tolerance:
    """The tolerance of relative ``rtol`` and absolute rtol * 1e-3 (the default of
    :func:`simulate` and of the flights)."""
    return Tolerance(float(rtol), float(rtol) * 1e-3)


def integrate(vehicle: Vehicle, sigma_of_t: Callable[[float], ArrayLike], y0: ArrayLike,
              span: tuple[float, float], t_eval: ArrayLike, tol: Tolerance,
              stop_at_surface: bool = False) -> SimulationResult:
    """Integrate y = (r, q, xi) from y0 over span = (t0, t1) under sigma(t) (DOP853, the
    tolerance ``tol``), sampled at t_eval.

    A :class:`Forcing` the compiled core understands runs there (:func:`geoauv.core.
    integrator.dop853`, the same method as scipy's to round-off); any other callable, or
    GEOAUV_REFERENCE=1, runs :func:`scipy.integrate.solve_ivp` on the same right-hand side.
    With ``tol.kinks`` it steps to the drag's kinks (:func:`integrate_with_kinks`; no
    surface event).
    """
    if tol.kinks:
        return integrate_with_kinks(vehicle, sigma_of_t, y0, span, t_eval, tol)
    y0, t_eval = np.asarray(y0, dtype=float), np.asarray(t_eval, dtype=float)
    rtol, atol = float(tol.rtol), float(tol.atol)
    if isinstance(sigma_of_t, Forcing) and sigma_of_t.compiled:
        result = _integrate_compiled(vehicle, sigma_of_t, y0, span, t_eval,
                                     Tolerance(rtol, atol), stop_at_surface)
        if result is not None:
            return result
    rhs = make_rhs(vehicle, sigma_of_t)
    t0 = span[0]
    sol = solve_ivp(rhs, span, y0, method="DOP853", rtol=rtol,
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

    alloc = kernel_allocation(allocator)
    if force.kernel is None or alloc is None:
        return Forcing(reference)
    return Forcing(reference, kernel_forcing.planned(force.kernel, alloc, truth_matrix, t0))


def feedback_plan(plan: Plan, forces: list[MotionForce], t: Array, sub: int
                  ) -> tuple[Array, Array]:
    """The plan's pose and twist at the feedback samples, ``sub`` a command step of ``t``."""
    dt = float(t[1] - t[0])
    _, pose, twist = planned_samples(plan, forces, np.arange((t.size - 1) * sub + 1) * dt / sub)
    return pose, twist


_ALLOCATIONS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def kernel_allocation(allocator: Allocator) -> Allocation | None:
    """The allocator as the compiled core reads it (once per allocator); None when its null
    space has more than two dimensions."""
    if allocator not in _ALLOCATIONS:
        _ALLOCATIONS[allocator] = allocation(allocator.pinv, allocator.null, allocator.low,
                                             allocator.high)
    return _ALLOCATIONS[allocator]


def bounded_thrust(allocator: Allocator, sigma: Array) -> Array:
    """``allocator.bounded(sigma)[0]``, in the compiled core where it can (a null space of at
    most two dimensions; out of the limits its exact least violation instead of scipy's
    linear program: the same optimum, :func:`geoauv.core.allocation.least_violation`); the
    reference with GEOAUV_REFERENCE=1."""
    alloc = None if reference_only() else kernel_allocation(allocator)
    if alloc is None:
        return allocator.bounded(sigma)[0]
    u = np.empty(allocator.matrix.shape[1])
    bounded(np.ascontiguousarray(sigma, dtype=float), alloc, u)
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


def integrate_with_kinks(vehicle: Vehicle, sigma_of_t: Callable[[float], ArrayLike],
                         y0: ArrayLike, span: tuple[float, float], t_eval: ArrayLike,
                         tol: Tolerance) -> SimulationResult:
    """:func:`integrate` from y0 over span = (t0, t1), sampled at t_eval, stepping to each
    zero of a twist component (the kinks of the drag's |x| x): the compiled DOP853 with
    ``kinks`` (``tol.kinks`` is taken as True), or under GEOAUV_REFERENCE=1 scipy's DOP853
    stepped the same way (:func:`_solve_with_kinks`); no surface event."""
    y0, t_eval = np.asarray(y0, dtype=float), np.asarray(t_eval, dtype=float)
    tol = Tolerance(float(tol.rtol), float(tol.atol), True)
    if isinstance(sigma_of_t, Forcing) and sigma_of_t.compiled:
        result = _integrate_compiled(vehicle, sigma_of_t, y0, span, t_eval, tol, False)
        if result is not None:
            return result
    return _result(*_solve_with_kinks(make_rhs, (vehicle, sigma_of_t), y0, span, t_eval,
                                      tol))


def _solve_with_kinks(rhs_of, problem, y0: Array, span: tuple[float, float], t_eval: Array,
                      tol: Tolerance) -> tuple[Array, Array]:
    """(t, y) at t_eval of scipy's DOP853 from y0 over span with each twist component's drag
    on one branch (``rhs_of(*problem, branch)``, :func:`make_rhs`), as
    :func:`geoauv.core.integrator.dop853` with ``kinks``: the branches are the signs at the
    start (a zero takes its rate's sign); a step that ends with a component of the other sign
    is cut at its first such zero (brentq on the step's interpolant), that branch flips and a
    new solver goes on from there with the step size the last one proposed."""
    t0, t1 = span
    branch = np.zeros(6)
    rhs = rhs_of(*problem, branch)
    rate = rhs(t0, y0)
    branch[:] = np.where((y0[7:] > 0) | ((y0[7:] == 0) & (rate[7:] >= 0)), 1.0, -1.0)
    t, y, first_step, samples = t0, y0, None, []
    while t < t1:
        solver = DOP853(rhs, t, y, t1, rtol=tol.rtol, atol=tol.atol, first_step=first_step)
        while solver.status == "running":
            if solver.step() is not None:
                raise InputError(f"simulation failed after t = {solver.t:.6g} s")
            dense, t_old, t = solver.dense_output(), solver.t_old, solver.t
            t, j = _first_kink(dense, solver.y, branch)
            keep = (t_eval > t_old) & (t_eval <= t)
            samples += list(zip(t_eval[keep], dense(t_eval[keep]).T, strict=True))
            if j >= 0:
                y, first_step = dense(t), min(solver.h_abs, t1 - t)
                branch[j] = -branch[j]
                break
    times = np.array([s for s, _ in samples])
    return times, np.array([v for _, v in samples]).reshape(times.size, y0.size)


def _first_kink(dense, y: Array, branch: Array) -> tuple[float, int]:
    """(time, twist component) of the first zero on the step's interpolant ``dense`` of a
    component that ends the step (at y) of the other sign than its branch; (t, -1): none."""
    t_kink, first = dense.t_max, -1
    for j in np.flatnonzero(y[7:] * branch < 0.0):
        if dense(dense.t_max)[7 + j] * branch[j] >= 0.0:  # the interpolant ends on the branch
            root = dense.t_max
        elif dense(dense.t_min)[7 + j] * branch[j] <= 0.0:  # it starts off it: a located zero
            root = dense.t_min  # turned back from (the compiled bisection's limit too)
        else:
            root = brentq(lambda s, c=7 + j: dense(s)[c], dense.t_min, dense.t_max,
                           xtol=4 * np.finfo(float).eps, rtol=4 * np.finfo(float).eps)
        if first < 0 or root < t_kink:  # a zero at the step's very end is one too
            t_kink, first = root, int(j)
    return t_kink, first


def _integrate_compiled(vehicle: Vehicle, forcing: Forcing, y0: Array,
                        span: tuple[float, float], t_eval: Array, tol: Tolerance,
                        stop_at_surface: bool) -> SimulationResult | None:
    """The compiled DOP853; None when the planned force left the allocation's limits (the
    reference path, which handles that case, then runs)."""
    t0, t1 = span
    ys, count, status, t_event, y_event, _ = dop853(
        y0, float(t0), float(t1), t_eval, tol, bool(stop_at_surface), of_vehicle(vehicle),
        forcing.kernel)
    if status == NOT_ALLOCATABLE:
        return None
    if status == STEP_TOO_SMALL:
        raise InputError(f"simulation stopped at t = {t_event:.6g} s: the step size collapsed "
                         f"(below the spacing of numbers, or more than "
                         f"{STEP_BUDGET + STEP_BUDGET_PER_S * (t1 - t0):.0f} steps "
                         f"for {t1 - t0:.6g} s): expected a vehicle whose dynamics are not so "
                         "stiff (metric G against drag) and forces that stay finite")
    t, y = t_eval[:count], ys[:count]
    if status == EVENT:
        t, y = np.append(t, t_event), np.vstack((y, y_event))
    return _result(t, y, status == EVENT)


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
