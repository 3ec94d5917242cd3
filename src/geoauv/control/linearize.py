"""The tracking error along a plan and its linearisation (docs/control.md, "Linearisation").

Error of a flown state (g, xi) against the plan (g_p, xi_p), all in body axes:

* pose error eta = log(g_p^-1 g) in se(3): (translation m, rotation rad) -- left-invariant,
  so it does not depend on where the plan is in the world;
* velocity error delta = xi - xi_p (m/s, rad/s).

For small errors, with the plan's body twist xi_p, its attitude R_p and its thrust u_p,

    eta_dot   = -ad(xi_p) eta + delta                       (kinematics, g_dot = g hat(xi))
    delta_dot = M^-1 (dN/dxi - 2 D |xi_p|) delta + M^-1 dP/dpsi psi + M^-1 T du

where N(xi) = (p x w, p x v + h x w), (p, h) = M xi, are the gyroscopic terms of eq. (2.2),
P the restoring force (eq. 2.5) of the attitude R = R_p exp(hat(psi)) (psi the rotational part
of eta) and T the thruster matrix. ``tests/test_control.py`` checks both blocks against finite
differences of the nonlinear error dynamics.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from geoauv import se3
from geoauv.core import lie
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]
STATE = 12  # (eta, delta)


def tracking_error(plan_pose: ArrayLike, plan_twist: ArrayLike, pose: ArrayLike,
                   twist: ArrayLike) -> Array:
    """e = (log(g_p^-1 g), xi - xi_p), shape (12,): m, rad, m/s, rad/s in body axes
    (:func:`geoauv.core.lie.tracking_error`)."""
    pose = np.asarray(pose, dtype=float)
    e = np.empty(12)
    lie.tracking_error(*(np.ascontiguousarray(x, dtype=float) for x in
                         (plan_pose, plan_twist, pose[:3, :3], pose[:3, 3], twist)), e)
    return e


def gyroscopic_jacobian(metric: ArrayLike, xi: ArrayLike) -> Array:
    """d/dxi of N(xi) = (p x w, p x v + h x w) with (p, h) = M xi (eq. 2.2's -C(xi) xi)."""
    m = np.asarray(metric, dtype=float)
    xi = np.asarray(xi, dtype=float)
    p, h = (m @ xi)[:3], (m @ xi)[3:]
    v, w = xi[:3], xi[3:]
    d_mu = np.block([[-se3.hat3(w), np.zeros((3, 3))], [-se3.hat3(v), -se3.hat3(w)]])
    direct = np.block([[np.zeros((3, 3)), se3.hat3(p)], [se3.hat3(p), se3.hat3(h)]])
    return d_mu @ m + direct


def restoring_jacobian(vehicle: Vehicle, rot: ArrayLike) -> Array:
    """dP/dpsi (6x3) at R for R exp(hat(psi)): k = R^T e3 moves by hat(k) psi (eq. 2.5)."""
    k = np.asarray(rot, dtype=float)[2, :]
    dk = se3.hat3(k)
    arm = vehicle.weight * se3.hat3(vehicle.center_of_gravity) - vehicle.buoyancy * se3.hat3(
        vehicle.center_of_buoyancy)
    return np.vstack(((vehicle.weight - vehicle.buoyancy) * dk, arm @ dk))


def error_jacobians(vehicle: Vehicle, rot: ArrayLike, xi: ArrayLike,
                    m_inv: Array | None = None, b: Array | None = None) -> tuple[Array, Array]:
    """Continuous-time (A, B) of the error dynamics at a plan point (R_p, xi_p).

    A is 12x12 on e = (eta, delta); B is 12xn on the thruster forces (N), B = [0; M^-1 T].
    ``m_inv`` (M^-1) and ``b`` (B) may be passed in when they are known already.
    """
    m_inv = vehicle.metric_inverse if m_inv is None else m_inv
    xi = np.asarray(xi, dtype=float)
    a = np.zeros((STATE, STATE))
    a[:6, :6] = -se3.ad(xi)
    a[:6, 6:] = np.eye(6)
    a[6:, 3:6] = m_inv @ restoring_jacobian(vehicle, rot)
    a[6:, 6:] = m_inv @ (gyroscopic_jacobian(vehicle.metric, xi)
                         - 2.0 * np.diag(vehicle.drag * np.abs(xi))
                         - np.diag(vehicle.linear_drag))
    return a, (input_matrix(vehicle) if b is None else b)


def input_matrix(vehicle: Vehicle) -> Array:
    """B = [0; M^-1 T] (12 x n): body acceleration per newton of each thruster."""
    b = np.zeros((STATE, len(vehicle.thrusters)))
    b[6:] = vehicle.metric_inverse @ vehicle.thruster_matrix
    return b


def discretize(a: ArrayLike, b: ArrayLike, dt: float) -> tuple[Array, Array]:
    """Zero-order-hold (Ad, Bd) over dt: expm of the augmented matrix [[A, B], [0, 0]] dt.

    ``a`` (..., n, n) and ``b`` (..., n, m) may be stacks: one expm call for all of them."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n, m = b.shape[-2:]
    aug = np.zeros(a.shape[:-2] + (n + m, n + m))
    aug[..., :n, :n], aug[..., :n, n:] = a, b
    e = expm(aug * dt)
    return e[..., :n, :n], e[..., :n, n:]
