"""The time-optimal trajectory of the full dynamics, for comparison: direct collocation.

Minimise the end time T over the state y = (r, q, xi) (position m, unit quaternion, body
twist) and the thruster forces u, on N intervals of length h = T / N, subject to

* the dynamics of :func:`geoauv.simulate.make_rhs` (eq. 2.2 and the kinematics on SE(3)),
  transcribed by Radau IIA collocation of degree 3 on each interval (order 5, L-stable: the
  LAUV's rotations are stiff, drag time constants of milliseconds against intervals of
  tenths of seconds, where the trapezoidal rule lets the nodes oscillate), the momentum
  equation written as M xi_dot = forces so that its defects are in N s;
* the thrust held constant on each interval (the zero-order hold a thruster table is flown
  with) and inside its limits shrunk by the margin, (1 - F) low <= u <= (1 - F) high;
* rest at the start and at the goal (the goal's quaternion, xi = 0);
* the centre kept below the surface by the vehicle's half height at every collocation point
  (the other obstacles are not modelled here).

Scaling: the end time is the variable tau = T / T_route (T_route the decoupling route's
duration, tau in [0.05, 2]), the objective is tau. The LAUV's six thrusters span five
directions: the null-space component of u does not change the dynamics, and a tie-break
``REGULARIZATION`` * mean(u^2 / limit^2) makes it unique (it changes the optimal T by about
that share, 1e-6). IPOPT's convergence tolerance is its default 1e-8 and its "acceptable"
early stop is switched off: a solve either converges (``Solve_Succeeded``) or says why not.

Warm start (:func:`_warm_start`): the decoupling route of :mod:`geoauv.planner` sampled at the
collocation times (poses, velocities) with its allocated thrusts at each interval's middle and
its duration; first on a coarse mesh (``COARSE`` intervals), whose solution, interpolated,
starts the fine one (``INTERVALS``). The answer is a local optimum of the discretised problem:
its thrust table, flown open loop in the real integrator, shows how well it holds
(``end_error_m``).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from geoauv import se3
from geoauv.allocation import Allocator
from geoauv.errors import PlanError
from geoauv.motion import Plan
from geoauv.simulate import Tolerance, integrate, thrust_function
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]
DEGREE = 3  # Radau IIA collocation points per interval
INTERVALS = 40
COARSE = 20
REGULARIZATION = 1e-6
TAU_BOUNDS = (0.05, 2.0)  # T / T_route
IPOPT = {"print_level": 0, "sb": "yes", "max_iter": 3000, "tol": 1e-8,
         "acceptable_iter": 0, "mu_strategy": "adaptive"}


@dataclass(frozen=True)
class Optimum:
    """Interval ends t (s), states y (N + 1 x 13) there, thrusts u (N + 1 x n: row k held on
    [t_k, t_k+1), the last row repeats the last interval's), and the open-loop check."""

    duration: float
    t: Array
    y: Array
    u: Array
    end_error_m: float
    solver_status: str
    iterations: int


def _dynamics(vehicle: Vehicle) -> ca.Function:
    """(y, u) -> (r_dot, q_dot, M xi_dot): eq. (2.2) of :func:`geoauv.core.rigid_body.dynamics`
    in CasADi, with |xi| smoothed at 0 (tests/test_collocation.py holds the two equal at
    sample states)."""
    y, u = ca.SX.sym("y", 13), ca.SX.sym("u", len(vehicle.thrusters))
    q, xi = y[3:7], y[7:]
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    s = 2.0 / ca.dot(q, q)
    rot = ca.vertcat(
        ca.horzcat(1 - s * (qy**2 + qz**2), s * (qx * qy - qw * qz), s * (qx * qz + qw * qy)),
        ca.horzcat(s * (qx * qy + qw * qz), 1 - s * (qx**2 + qz**2), s * (qy * qz - qw * qx)),
        ca.horzcat(s * (qx * qz - qw * qy), s * (qy * qz + qw * qx), 1 - s * (qx**2 + qy**2)))
    down = rot[2, :].T
    momentum = ca.DM(vehicle.metric) @ xi
    p, h, v, w = momentum[:3], momentum[3:], xi[:3], xi[3:]
    coriolis = ca.vertcat(ca.cross(p, w), ca.cross(p, v) + ca.cross(h, w))
    wb = vehicle.weight - vehicle.buoyancy
    arm = ca.DM(vehicle.weight * np.array(vehicle.center_of_gravity)
                - vehicle.buoyancy * np.array(vehicle.center_of_buoyancy))
    restoring = ca.vertcat(wb * down, ca.cross(arm, down))
    drag = (ca.DM(vehicle.drag) * ca.sqrt(xi * xi + 1e-10) * xi  # |xi| xi, smoothed at 0
            + ca.DM(vehicle.linear_drag) * xi)
    forces = ca.DM(vehicle.thruster_matrix) @ u + coriolis - drag + restoring
    q_dot = 0.5 * ca.vertcat(-qx * w[0] - qy * w[1] - qz * w[2],
                             qw * w[0] + qy * w[2] - qz * w[1],
                             qw * w[1] + qz * w[0] - qx * w[2],
                             qw * w[2] + qx * w[1] - qy * w[0])
    return ca.Function("f", [y, u], [ca.vertcat(rot @ v, q_dot, forces)])


def _radau() -> tuple[Array, Array]:
    """Collocation times c (0 and the DEGREE Radau points in (0, 1]) and the derivative
    matrix C: the Lagrange interpolant through y at c has the derivative sum_j C[j, r] y_j
    at c_r (times the interval length)."""
    c = np.r_[0.0, ca.collocation_points(DEGREE, "radau")]
    deriv = np.zeros((DEGREE + 1, DEGREE + 1))
    for j in range(DEGREE + 1):
        basis = np.poly1d([1.0])
        for r in range(DEGREE + 1):
            if r != j:
                basis *= np.poly1d([1.0, -c[r]]) / (c[j] - c[r])
        deriv[j] = np.polyder(basis)(c)
    return c, deriv


def _warm_start(vehicle: Vehicle, plan: Plan, intervals: int) -> tuple[Array, Array]:
    """The plan's states at every collocation time (intervals x (DEGREE + 1) + 1 rows, the
    quaternions in one hemisphere) and its allocated thrusts at each interval's middle."""
    c, _ = _radau()
    h = plan.duration / intervals
    times = np.r_[(np.arange(intervals)[:, None] + c[None, :]).ravel() * h, plan.duration]
    allocator = Allocator(vehicle)
    states = []
    for time in np.minimum(times, plan.duration):
        pose = plan.pose(time)
        quat = se3.matrix_to_quat(pose[:3, :3])
        if states and np.dot(quat, states[-1][3:7]) < 0:
            quat = -quat
        states.append(np.concatenate((pose[:3, 3], quat, plan.body_velocity(time))))
    thrusts = [allocator.bounded(plan.force(vehicle, (k + 0.5) * h))[0]
               for k in range(intervals)]
    return np.array(states), np.array(thrusts)


@dataclass
class _Guess:
    """A starting point: states at every collocation time, thrusts per interval, tau."""

    y: Array
    u: Array
    tau: float


def _solve(vehicle: Vehicle, start: Array, goal: Array, t_route: float, margin: float,
           guess: _Guess) -> tuple[_Guess, str, int]:
    """One IPOPT solve on len(guess.u) intervals; the solution as a new _Guess."""
    intervals, n = guess.u.shape
    c, deriv = _radau()
    f = _dynamics(vehicle)
    opti = ca.Opti()
    y = opti.variable(13, intervals * (DEGREE + 1) + 1)
    u, tau = opti.variable(n, intervals), opti.variable()
    h = tau * t_route / intervals
    metric = ca.DM(vehicle.metric)
    for k in range(intervals):
        cols = [k * (DEGREE + 1) + j for j in range(DEGREE + 1)]
        for r in range(1, DEGREE + 1):
            slope = sum(deriv[j, r] * y[:, cols[j]] for j in range(DEGREE + 1))
            rates = h * f(y[:, cols[r]], u[:, k])
            opti.subject_to(slope[:7] == rates[:7])
            opti.subject_to(metric @ slope[7:] == rates[7:])
        opti.subject_to(y[:, cols[-1] + 1] == y[:, cols[-1]])  # Radau: c = 1 ends the interval
    low, high = ((1.0 - margin) * v for v in vehicle.thrust_limits)
    opti.subject_to(opti.bounded(np.tile(low[:, None], intervals), u,
                                 np.tile(high[:, None], intervals)))
    opti.subject_to(y[:, 0] == start)
    opti.subject_to(y[:3, -1] == goal[:3])
    opti.subject_to(_attitude_error(goal[3:7], y[3:7, -1]) == 0)
    opti.subject_to(y[7:, -1] == 0)
    opti.subject_to(y[2, :] >= 0.5 * vehicle.dimensions[2])  # below the surface
    opti.subject_to(opti.bounded(TAU_BOUNDS[0], tau, TAU_BOUNDS[1]))
    scale = np.maximum(high, -low)[:, None]
    opti.minimize(tau + REGULARIZATION * ca.sumsqr(u / scale) / u.numel())
    opti.set_initial(y, guess.y.T)
    opti.set_initial(u, guess.u.T)
    opti.set_initial(tau, guess.tau)
    opti.solver("ipopt", {"print_time": False}, IPOPT)
    try:
        opti.solve()
        status = "Solve_Succeeded"
    except RuntimeError:
        status = str(opti.stats()["return_status"])
    value = opti.debug.value
    answer = _Guess(np.array(value(y)).T, np.array(value(u)).T.reshape(intervals, n),
                    float(value(tau)))
    return answer, status, int(opti.stats()["iter_count"])


def _attitude_error(goal: Array, q: ca.MX) -> ca.MX:
    """The vector part of conj(goal) q: zero iff q is the goal's attitude (either sign).

    Three conditions, not four: the dynamics keep |q| (nearly, once discretised), so fixing
    all four components at the end would make the constraints nearly dependent, and IPOPT's
    multipliers blow up."""
    gw, gv = float(goal[0]), ca.DM(goal[1:])
    return gw * q[1:] - q[0] * gv - ca.cross(gv, q[1:])


def _refine(guess: _Guess, intervals: int) -> _Guess:
    """The guess on a finer mesh: states interpolated linearly in time (quaternions
    renormalised), each thrust the one of the coarse interval that holds the fine middle."""
    c, _ = _radau()
    coarse = len(guess.u)
    old = np.r_[(np.arange(coarse)[:, None] + c[None, :]).ravel() / coarse, 1.0]
    new = np.r_[(np.arange(intervals)[:, None] + c[None, :]).ravel() / intervals, 1.0]
    order = np.argsort(old, kind="stable")
    y = np.column_stack([np.interp(new, old[order], guess.y[order, i]) for i in range(13)])
    y[:, 3:7] /= np.linalg.norm(y[:, 3:7], axis=1, keepdims=True)
    middle = ((np.arange(intervals) + 0.5) / intervals * coarse).astype(int)
    return _Guess(y, guess.u[middle], guess.tau)


def optimum(vehicle: Vehicle, plan: Plan, margin: float = 0.0, intervals: int = INTERVALS,
            coarse: int = COARSE) -> Optimum:
    """The least-time trajectory from the plan's start to its end, at rest at both
    (warm-started from the plan on ``coarse`` intervals, then on ``intervals``)."""
    y0, u0 = _warm_start(vehicle, plan, coarse)
    start, goal = y0[0], y0[-1]
    guess, status, iterations = _solve(vehicle, start, goal, plan.duration, margin,
                                       _Guess(y0, u0, 1.0))
    if status != "Solve_Succeeded":  # the coarse mesh failed: start the fine one afresh
        y0, u0 = _warm_start(vehicle, plan, intervals)
        guess = _Guess(y0, u0, 1.0)
    else:
        guess = _refine(guess, intervals)
    guess, status, more = _solve(vehicle, start, goal, plan.duration, margin, guess)
    if status != "Solve_Succeeded":
        raise PlanError(f"IPOPT did not converge ({status} after {iterations + more} "
                        "iterations): expected a problem it solves; try the decoupling method",
                        field="method", value="collocation")
    duration = guess.tau * plan.duration
    t = np.linspace(0.0, duration, intervals + 1)
    ends = guess.y[::DEGREE + 1]
    u = np.vstack((guess.u, guess.u[-1:]))
    return Optimum(duration, t, ends, u, _end_error(vehicle, plan, t, guess.u), status,
                   iterations + more)


def _end_error(vehicle: Vehicle, plan: Plan, t: Array, u: Array) -> float:
    """Distance (m) from the goal after flying the thrust table open loop, each row held on
    its interval (the real integrator, DOP853)."""
    start = plan.motions[0].start
    y = np.concatenate((start[:3, 3], se3.matrix_to_quat(start[:3, :3]), np.zeros(6)))
    for k, row in enumerate(u):
        y = integrate(vehicle, thrust_function(vehicle, row), y, (t[k], t[k + 1]), [t[k + 1]],
                      Tolerance(1e-10, 1e-13)).state()
    return float(np.linalg.norm(y[:3] - plan.motions[-1].end[:3, 3]))
