"""Rotations and rigid motions: SO(3), SE(3), and the kinematics of the body frame.

Conventions (docs/conventions.md): body axes b1 fore, b2 starboard, b3 keel; inertial axis s3
points down. Euler angles are zyx (roll phi, pitch theta, yaw psi) with
R = Rz(psi) Ry(theta) Rx(phi) mapping body to inertial coordinates, so r_dot = R nu; theta > 0
is bow up. Quaternions are unit and scalar-first, q = (w, x, y, z). A twist xi = (nu, Omega)
holds the body-frame linear velocity (m/s) then the body-frame angular velocity (rad/s).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from geoauv.core import lie

Array = NDArray[np.float64]


def rot_x(angle: float) -> Array:
    """Active rotation by ``angle`` (rad) about the first axis."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> Array:
    """Active rotation by ``angle`` (rad) about the second axis."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> Array:
    """Active rotation by ``angle`` (rad) about the third axis."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def euler_to_matrix(euler: ArrayLike) -> Array:
    """Body-to-inertial rotation R = Rz(psi) Ry(theta) Rx(phi) from (phi, theta, psi) in rad.

    This is the zyx matrix of Fossen; the thesis's eq. (2.1) prints a transposed xyz product.
    """
    phi, theta, psi = np.asarray(euler, dtype=float)
    return lie.euler_matrix(float(phi), float(theta), float(psi))


def matrix_to_euler(rot: ArrayLike) -> Array:
    """Euler angles (phi, theta, psi) in rad of a rotation matrix; theta in [-pi/2, pi/2]."""
    return lie.matrix_euler(np.ascontiguousarray(rot, dtype=float))


def quat_to_matrix(q: ArrayLike) -> Array:
    """Rotation matrix of a quaternion (w, x, y, z); the quaternion is normalised first
    (:func:`geoauv.core.lie.quat_matrix`)."""
    return lie.quat_matrix(np.ascontiguousarray(q, dtype=float))


def matrix_to_quat(rot: ArrayLike) -> Array:
    """Unit quaternion (w, x, y, z) with w >= 0 of a rotation matrix (Shepperd's method,
    :func:`geoauv.core.lie.matrix_quat`)."""
    return lie.matrix_quat(np.ascontiguousarray(rot, dtype=float))


def euler_to_quat(euler: ArrayLike) -> Array:
    """Unit quaternion (w, x, y, z) of zyx Euler angles (phi, theta, psi) in rad."""
    return matrix_to_quat(euler_to_matrix(euler))


def quat_to_euler(q: ArrayLike) -> Array:
    """zyx Euler angles (phi, theta, psi) in rad of a quaternion (w, x, y, z)."""
    return matrix_to_euler(quat_to_matrix(q))


def quat_derivative(q: ArrayLike, omega: ArrayLike) -> Array:
    """q_dot = 1/2 q * (0, Omega) for the body angular velocity Omega (rad/s)."""
    w, x, y, z = q
    p, r, s = omega
    return 0.5 * np.array(
        [-x * p - y * r - z * s, w * p + y * s - z * r,
         w * r + z * p - x * s, w * s + x * r - y * p]
    )


def hat3(v: ArrayLike) -> Array:
    """The skew matrix S(v) with S(v) a = v x a."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def vee3(s: ArrayLike) -> Array:
    """Inverse of :func:`hat3`."""
    m = np.asarray(s, dtype=float)
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


def hat(xi: ArrayLike) -> Array:
    """4x4 matrix of the twist xi = (nu, Omega) in se(3)."""
    xi = np.asarray(xi, dtype=float)
    out = np.zeros((4, 4))
    out[:3, :3] = hat3(xi[3:])
    out[:3, 3] = xi[:3]
    return out


def vee(m: ArrayLike) -> Array:
    """Inverse of :func:`hat`: the twist (nu, Omega) of a 4x4 se(3) matrix."""
    m = np.asarray(m, dtype=float)
    return np.concatenate((m[:3, 3], vee3(m[:3, :3])))


def pose_matrix(position: ArrayLike, rot: ArrayLike) -> Array:
    """Homogeneous 4x4 matrix [[R, r], [0, 1]] of a pose (r in m, R body to inertial)."""
    g = np.eye(4)
    g[:3, :3] = rot
    g[:3, 3] = position
    return g


def exp(xi: ArrayLike) -> Array:
    """Group exponential exp(hat(xi)) in SE(3) (closed form: Rodrigues and its V matrix;
    :func:`geoauv.core.lie.exp`)."""
    return lie.exp(np.ascontiguousarray(xi, dtype=float))


def exp_along(xi: ArrayLike, s: ArrayLike) -> Array:
    """exp(s_j xi) for many s_j at once (N x 4 x 4): with theta = s |w| and K = hat(w / |w|),
    R = I + sin(theta) K + (1 - cos(theta)) K^2 and
    p = s v + (1 - cos(theta)) / |w| K v + (s - sin(theta) / |w|) K^2 v."""
    xi, s = np.asarray(xi, dtype=float), np.atleast_1d(np.asarray(s, dtype=float))
    v, w = xi[:3], xi[3:]
    angle = float(np.linalg.norm(w))
    out = np.zeros((len(s), 4, 4))
    out[:, 3, 3] = 1.0
    out[:, :3, 3] = np.multiply.outer(s, v)
    out[:, :3, :3] = np.eye(3)
    if angle > 1e-12:
        k = hat3(w / angle)
        theta = s * angle
        out[:, :3, :3] += (np.multiply.outer(np.sin(theta), k)
                           + np.multiply.outer(1.0 - np.cos(theta), k @ k))
        out[:, :3, 3] += (np.multiply.outer((1.0 - np.cos(theta)) / angle, k @ v)
                          + np.multiply.outer(s - np.sin(theta) / angle, k @ k @ v))
    return out


NEAR_PI = lie.NEAR_PI  # rad: closer to pi, the axis comes from the symmetric part of R


def log(g: ArrayLike) -> Array:
    """Twist xi with exp(xi) = g, rotation angle in [0, pi]; inverse of :func:`exp` (at a
    rotation by exactly pi, one of the two logs; :func:`geoauv.core.lie.log`)."""
    return lie.log(np.ascontiguousarray(g, dtype=float))


def attitude_angle(plan_rot: ArrayLike, rot: ArrayLike) -> Array:
    """Angle (rad) of plan_rot^T rot, over any leading axes, from the chord
    |plan_rot - rot|_F = 2 sqrt(2) sin(angle / 2) (no arccos round-off near 0)."""
    chord = np.linalg.norm(np.asarray(plan_rot) - np.asarray(rot), axis=(-2, -1))
    return 2.0 * np.arcsin(np.clip(chord / (2.0 * math.sqrt(2.0)), 0.0, 1.0))


def ad(xi: ArrayLike) -> Array:
    """6x6 matrix of ad_xi on se(3): ad_xi eta = [xi, eta] for left-invariant fields.

    With xi = (v, w): [xi, eta] = (w x v_eta - w_eta x v, w x w_eta).
    """
    xi = np.asarray(xi, dtype=float)
    out = np.zeros((6, 6))
    out[:3, :3] = hat3(xi[3:])
    out[:3, 3:] = hat3(xi[:3])
    out[3:, 3:] = hat3(xi[3:])
    return out


def euler_rate_matrix(euler: ArrayLike) -> Array:
    """T(Theta) with (phi, theta, psi)_dot = T(Theta) Omega (zyx; singular at theta = +-pi/2)."""
    phi, theta, _ = np.asarray(euler, dtype=float)
    return lie.euler_rate_matrix(float(phi), float(theta))


def kinematics_matrix(euler: ArrayLike) -> Array:
    """J(eta) with eta_dot = J(eta) (nu, Omega): blockdiag(R, T(Theta)) (Fossen, eq. 2.40)."""
    out = np.zeros((6, 6))
    out[:3, :3] = euler_to_matrix(euler)
    out[3:, 3:] = euler_rate_matrix(euler)
    return out
