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


def hat3_stack(v: ArrayLike) -> Array:
    """The skew matrices S(v) (..., 3, 3) of vectors v (..., 3): S(v) a = v x a."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -z, y, -x
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = z, -y, x
    return out


def gyroscopic_jacobian(metric: ArrayLike, xi: ArrayLike) -> Array:
    """d/dxi of N(xi) = (p x w, p x v + h x w) with (p, h) = M xi (eq. 2.2's -C(xi) xi):
    (..., 6, 6) for twists xi (..., 6)."""
    m = np.asarray(metric, dtype=float)
    xi = np.asarray(xi, dtype=float)
    mu = xi @ m.T
    hp, hh, hv, hw = (hat3_stack(x) for x in (mu[..., :3], mu[..., 3:], xi[..., :3],
                                              xi[..., 3:]))
    d_mu = np.zeros(xi.shape[:-1] + (6, 6))
    d_mu[..., :3, :3], d_mu[..., 3:, :3], d_mu[..., 3:, 3:] = -hw, -hv, -hw
    direct = np.zeros_like(d_mu)
    direct[..., :3, 3:], direct[..., 3:, :3], direct[..., 3:, 3:] = hp, hp, hh
    return d_mu @ m + direct


def restoring_jacobian(vehicle: Vehicle, rot: ArrayLike) -> Array:
    """dP/dpsi (..., 6, 3) at attitudes R (..., 3, 3) for R exp(hat(psi)): k = R^T e3 moves
    by hat(k) psi (eq. 2.5)."""
    dk = hat3_stack(np.asarray(rot, dtype=float)[..., 2, :])
    arm = vehicle.weight * se3.hat3(vehicle.center_of_gravity) - vehicle.buoyancy * se3.hat3(
        vehicle.center_of_buoyancy)
    return np.concatenate(((vehicle.weight - vehicle.buoyancy) * dk, arm @ dk), axis=-2)


def error_jacobians(vehicle: Vehicle, rot: ArrayLike, xi: ArrayLike,
                    m_inv: Array | None = None, b: Array | None = None) -> tuple[Array, Array]:
    """Continuous-time (A, B) of the error dynamics at plan points (R_p, xi_p).

    A is (..., 12, 12) on e = (eta, delta) for attitudes ``rot`` (..., 3, 3) and body twists
    ``xi`` (..., 6) (one point or a stack of them); B is 12xn on the thruster forces (N),
    B = [0; M^-1 T]. ``m_inv`` (M^-1) and ``b`` (B) may be passed in when they are known
    already.
    """
    m_inv = vehicle.metric_inverse if m_inv is None else m_inv
    xi = np.asarray(xi, dtype=float)
    a = np.zeros(xi.shape[:-1] + (STATE, STATE))
    hv, hw = hat3_stack(xi[..., :3]), hat3_stack(xi[..., 3:])
    a[..., :3, :3], a[..., :3, 3:6], a[..., 3:6, 3:6] = -hw, -hv, -hw  # -ad(xi)
    a[..., :6, 6:] = np.eye(6)
    a[..., 6:, 3:6] = m_inv @ restoring_jacobian(vehicle, rot)
    damping = gyroscopic_jacobian(vehicle.metric, xi)
    diagonal = np.arange(6)
    damping[..., diagonal, diagonal] -= 2.0 * (vehicle.drag * np.abs(xi))
    damping[..., diagonal, diagonal] -= vehicle.linear_drag
    a[..., 6:, 6:] = m_inv @ damping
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
