"""The time-optimal trajectory of the full dynamics, for comparison: direct collocation.

Minimise the end time T over the state y = (r, q, xi) (position m, unit quaternion, body
twist) and the thruster forces u at N + 1 nodes t_k = k T / N, subject to

* the dynamics of :func:`geoauv.simulate.make_rhs` (eq. 2.2 and the kinematics on SE(3)),
  transcribed by the trapezoidal rule y_{k+1} = y_k + h/2 (f(y_k, u_k) + f(y_{k+1}, u_{k+1}));
* every thrust inside its limits shrunk by the margin, (1 - F) low <= u_k <= (1 - F) high;
* rest at the start and at the goal (the goal's quaternion, xi = 0);
* the centre kept below the surface by the vehicle's half height (the other obstacles are not
  modelled here).

CasADi builds the problem with exact derivatives and IPOPT solves it, warm-started from the
decoupling route of :mod:`geoauv.planner` (its poses, velocities and allocated thrusts
resampled at the nodes). The answer is a local optimum of the discretised problem: its thrust
table, flown open loop in the real integrator, shows how well it holds (``end_error_m``).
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
from geoauv.simulate import simulate
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]
NODES = 40


@dataclass(frozen=True)
class Optimum:
    """Nodes t (s), states y (nodes x 13), thrusts u (nodes x n), and the open-loop check."""

    duration: float
    t: Array
    y: Array
    u: Array
    end_error_m: float
    solver_status: str


def _dynamics(vehicle: Vehicle) -> ca.Function:
    """f(y, u) in CasADi symbols: the same equations as simulate.make_rhs."""
    y, u = ca.SX.sym("y", 13), ca.SX.sym("u", len(vehicle.thrusters))
    q, xi = y[3:7], y[7:]
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    s = 2.0 / ca.dot(q, q)
    rot = ca.vertcat(
        ca.horzcat(1 - s * (qy**2 + qz**2), s * (qx * qy - qw * qz), s * (qx * qz + qw * qy)),
        ca.horzcat(s * (qx * qy + qw * qz), 1 - s * (qx**2 + qz**2), s * (qy * qz - qw * qx)),
        ca.horzcat(s * (qx * qz - qw * qy), s * (qy * qz + qw * qx), 1 - s * (qx**2 + qy**2)))
    down = rot[2, :].T
    m = ca.DM(vehicle.metric)
    momentum = m @ xi
    p, h, v, w = momentum[:3], momentum[3:], xi[:3], xi[3:]
    coriolis = ca.vertcat(ca.cross(p, w), ca.cross(p, v) + ca.cross(h, w))
    wb = vehicle.weight - vehicle.buoyancy
    arm = ca.DM(vehicle.weight * np.array(vehicle.center_of_gravity)
                - vehicle.buoyancy * np.array(vehicle.center_of_buoyancy))
    restoring = ca.vertcat(wb * down, ca.cross(arm, down))
    drag = ca.DM(vehicle.drag) * ca.sqrt(xi * xi + 1e-10) * xi  # |xi| xi, smoothed at 0
    sigma = ca.DM(vehicle.thruster_matrix) @ u
    xi_dot = ca.solve(m, sigma + coriolis - drag + restoring)
    q_dot = 0.5 * ca.vertcat(-qx * w[0] - qy * w[1] - qz * w[2],
                             qw * w[0] + qy * w[2] - qz * w[1],
                             qw * w[1] + qz * w[0] - qx * w[2],
                             qw * w[2] + qx * w[1] - qy * w[0])
    return ca.Function("f", [y, u], [ca.vertcat(rot @ v, q_dot, xi_dot)])


def _warm_start(vehicle: Vehicle, plan: Plan, nodes: int) -> tuple[Array, Array, float]:
    """States and thrusts of a kinematic plan at ``nodes`` + 1 equally spaced times."""
    t = np.linspace(0.0, plan.duration, nodes + 1)
    allocator = Allocator(vehicle)
    y, u = [], []
    for k, time in enumerate(t):
        pose = plan.pose(time)
        quat = se3.matrix_to_quat(pose[:3, :3])
        if k and np.dot(quat, y[-1][3:7]) < 0:
            quat = -quat  # keep one hemisphere
        y.append(np.concatenate((pose[:3, 3], quat, plan.body_velocity(time))))
        u.append(allocator.bounded(plan.force(vehicle, time))[0])
    return np.array(y), np.array(u), plan.duration


def optimum(vehicle: Vehicle, plan: Plan, margin: float = 0.0,
            nodes: int = NODES) -> Optimum:
    """The least-time trajectory from the plan's start to its end, at rest at both."""
    f = _dynamics(vehicle)
    y_guess, u_guess, t_guess = _warm_start(vehicle, plan, nodes)
    n = len(vehicle.thrusters)
    opti = ca.Opti()
    y, u, total = opti.variable(13, nodes + 1), opti.variable(n, nodes + 1), opti.variable()
    h = total / nodes
    for k in range(nodes):
        step = f(y[:, k], u[:, k]) + f(y[:, k + 1], u[:, k + 1])
        opti.subject_to(y[:, k + 1] == y[:, k] + h / 2 * step)
    low, high = ((1.0 - margin) * v for v in vehicle.thrust_limits)
    opti.subject_to(opti.bounded(np.tile(low[:, None], nodes + 1), u,
                                 np.tile(high[:, None], nodes + 1)))
    opti.subject_to(y[:, 0] == y_guess[0])
    opti.subject_to(y[:3, -1] == y_guess[-1, :3])
    opti.subject_to(y[3:7, -1] == y_guess[-1, 3:7])
    opti.subject_to(y[7:, -1] == 0)
    opti.subject_to(y[2, :] >= 0.5 * vehicle.dimensions[2])  # below the surface
    opti.subject_to(opti.bounded(0.05 * t_guess, total, 2.0 * t_guess))
    opti.minimize(total)
    opti.set_initial(y, y_guess.T)
    opti.set_initial(u, u_guess.T)
    opti.set_initial(total, t_guess)
    opti.solver("ipopt", {"print_time": False},
                {"print_level": 0, "max_iter": 3000, "tol": 1e-8, "sb": "yes"})
    try:
        sol = opti.solve()
    except RuntimeError as exc:
        raise PlanError(f"IPOPT did not converge ({exc}): expected a problem it solves; "
                        "try --method decoupling", source="--method collocation") from None
    duration = float(sol.value(total))
    t = np.linspace(0.0, duration, nodes + 1)
    ys, us = np.array(sol.value(y)).T, np.array(sol.value(u)).T
    return Optimum(duration, t, ys, us, _end_error(vehicle, plan, t, us),
                   str(opti.stats()["return_status"]))


def _end_error(vehicle: Vehicle, plan: Plan, t: Array, u: Array) -> float:
    """Distance (m) from the goal after flying the thrust table open loop (linear in t)."""
    start = plan.motions[0].start
    result = simulate(vehicle, (t, u), float(t[-1]), start[:3, 3],
                      se3.matrix_to_euler(start[:3, :3]), rtol=1e-10)
    return float(np.linalg.norm(result.position[-1] - plan.motions[-1].end[:3, 3]))
