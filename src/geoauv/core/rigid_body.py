"""The submerged rigid body of thesis section 2, in body axes: the right-hand side (2.2)
(with the restoring force of eq. 2.5, the quadratic drag of eq. 2.4 and a linear damping
-L xi beside it: zero for the LAUV, identified for the BlueROV2) and the kinematics of
y = (r, q, xi) on SE(3).

y: inertial position r (m, s3 down), unit quaternion q = (w, x, y, z) of the body-to-inertial
rotation, body twist xi = (nu, Omega) (m/s, rad/s); sigma = (phi, tau) (N, N m).

    G xi_dot = sigma + (p x Omega, p x nu + h x Omega) - D |xi| xi - L xi + P(k),   (p, h) = G xi

with k = R^T e3 the down axis in body axes and P(k) = ((W - B) k, (W r_G - B r_B) x k).
:mod:`geoauv.dynamics` gives the same equations to array code, and its geometric form (2.6)
(through the Levi-Civita connection) is the independent check of this one.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]
Mat6 = tuple[Vec6, Vec6, Vec6, Vec6, Vec6, Vec6]  # a 6x6 matrix by rows


class Body(NamedTuple):
    """A vehicle as the kernels read it.

    Tuples of floats, not arrays (as :class:`geoauv.core.forcing.Motion`): numba passes them
    by value, with no reference counting. Each array of a tuple handed to a function costs
    two atomic counts, and a flight evaluates eq. (2.2) some 150,000 times (issue 25)."""

    metric: Mat6  # G, rigid body and added mass
    metric_inv: Mat6  # G^-1
    drag: Vec6  # D, quadratic drag coefficients
    linear: Vec6  # L, linear damping coefficients (N s/m, N m s/rad)
    weight_minus_buoyancy: float  # W - B (N)
    arm: Vec3  # W r_G - B r_B (N m)


def _floats(values: ArrayLike) -> tuple:
    """An array as (nested) tuples of Python floats: one numba type, whatever its flags."""
    array = np.asarray(values, dtype=float)
    if array.ndim == 1:
        return tuple(float(v) for v in array)
    return tuple(_floats(row) for row in array)


def body(metric: ArrayLike, drag: ArrayLike, weight: float, buoyancy: float, cg: ArrayLike,
         cb: ArrayLike, linear: ArrayLike = (0.0,) * 6) -> Body:
    """The :class:`Body` of a vehicle's metric, quadratic drags, weight and buoyancy (N),
    centres of gravity and buoyancy (m, body axes) and linear damping (none by default)."""
    m = np.asarray(metric, dtype=float)
    arm = weight * np.asarray(cg, float) - buoyancy * np.asarray(cb, float)
    return Body(_floats(m), _floats(np.linalg.inv(m)), _floats(drag), _floats(linear),
                float(weight - buoyancy), _floats(arm))


def of_vehicle(vehicle) -> Body:
    """The :class:`Body` of a :class:`geoauv.vehicle.Vehicle`."""
    return body(vehicle.metric, vehicle.drag, vehicle.weight, vehicle.buoyancy,
                vehicle.center_of_gravity, vehicle.center_of_buoyancy, vehicle.linear_drag)


@njit(cache=True, inline="always")
def row_times(mat, r, a, b, c, d, e, f):
    """Row r of a 6x6 matrix (:data:`Mat6`) times (a..f)."""
    row = mat[r]
    return (row[0] * a + row[1] * b + row[2] * c + row[3] * d + row[4] * e + row[5] * f)


@njit(cache=True, inline="always")
def restoring(k0, k1, k2, weight_minus_buoyancy, arm):
    """P(k) (N, N m) of eq. (2.5) times G: gravity at r_G and buoyancy at r_B for the down
    axis k in body axes."""
    wb, mx, my, mz = weight_minus_buoyancy, arm[0], arm[1], arm[2]
    return (wb * k0, wb * k1, wb * k2, my * k2 - mz * k1, mz * k0 - mx * k2, mx * k1 - my * k0)


# The branch of |x| each twist component's drag is taken on (see :func:`drag`): ABS, |x| itself
ABS = np.zeros(6)


@njit(cache=True, inline="always")
def drag(d, lin, x, branch):
    """F_drag = -(D |x| x + L x) of one axis (eq. 2.4 with |x| x for x^2, and the linear
    damping L; L = 0 adds an exact zero). ``branch`` 0: |x| itself; +-1: |x| taken as
    branch x, the smooth branch on which x keeps that sign (the same number there; an
    integrator that steps to each zero of x follows it between them: |x| x has a kink at 0)."""
    speed = abs(x) if branch == 0.0 else branch * x
    return -(d * speed * x + lin * x)


@njit(cache=True, inline="always")
def force_balance(b, k0, k1, k2, xi, sigma, branch):
    """G xi_dot (N, N m, a 6-tuple) of eq. (2.2): sigma, the gyroscopic force of the
    momentum (p, h) = G xi, drag (on the ``branch`` of each axis, :func:`drag`) and the
    restoring force at the down axis k (body axes)."""
    v1, v2, v3, w1, w2, w3 = xi[0], xi[1], xi[2], xi[3], xi[4], xi[5]
    m, d, lin = b.metric, b.drag, b.linear
    p1, p2, p3 = (row_times(m, 0, v1, v2, v3, w1, w2, w3),
                  row_times(m, 1, v1, v2, v3, w1, w2, w3),
                  row_times(m, 2, v1, v2, v3, w1, w2, w3))
    h1, h2, h3 = (row_times(m, 3, v1, v2, v3, w1, w2, w3),
                  row_times(m, 4, v1, v2, v3, w1, w2, w3),
                  row_times(m, 5, v1, v2, v3, w1, w2, w3))
    r1, r2, r3, r4, r5, r6 = restoring(k0, k1, k2, b.weight_minus_buoyancy, b.arm)
    c = branch  # each axis's branch of |x|
    return (sigma[0] + p2 * w3 - p3 * w2 + drag(d[0], lin[0], v1, c[0]) + r1,
            sigma[1] + p3 * w1 - p1 * w3 + drag(d[1], lin[1], v2, c[1]) + r2,
            sigma[2] + p1 * w2 - p2 * w1 + drag(d[2], lin[2], v3, c[2]) + r3,
            sigma[3] + p2 * v3 - p3 * v2 + h2 * w3 - h3 * w2 + drag(d[3], lin[3], w1, c[3]) + r4,
            sigma[4] + p3 * v1 - p1 * v3 + h3 * w1 - h1 * w3 + drag(d[4], lin[4], w2, c[4]) + r5,
            sigma[5] + p1 * v2 - p2 * v1 + h1 * w2 - h2 * w1 + drag(d[5], lin[5], w3, c[5]) + r6)


@njit(cache=True, inline="always")
def acceleration(b, k0, k1, k2, xi, sigma, out):
    """xi_dot (m/s^2, rad/s^2) of eq. (2.2) into out (6): G^-1 of :func:`force_balance`."""
    branch_acceleration(b, k0, k1, k2, xi, sigma, ABS, out)


@njit(cache=True, inline="always")
def branch_acceleration(b, k0, k1, k2, xi, sigma, branch, out):
    """:func:`acceleration` with each axis's drag on its ``branch`` (:func:`drag`)."""
    f1, f2, f3, f4, f5, f6 = force_balance(b, k0, k1, k2, xi, sigma, branch)
    inv = b.metric_inv
    for i in range(6):
        out[i] = row_times(inv, i, f1, f2, f3, f4, f5, f6)


@njit(cache=True, inline="always")
def dynamics(y, b, sigma, out):
    """dy/dt (13) of y = (r, q, xi) under the body force sigma into out: r_dot = R nu,
    q_dot = q (0, Omega) / 2 and eq. (2.2)."""
    branch_dynamics(y, b, sigma, ABS, out)


@njit(cache=True, inline="always")
def branch_dynamics(y, b, sigma, branch, out):
    """:func:`dynamics` with each twist component's drag on its ``branch`` (:func:`drag`)."""
    qw, qx, qy, qz = y[3], y[4], y[5], y[6]
    v1, v2, v3, w1, w2, w3 = y[7], y[8], y[9], y[10], y[11], y[12]
    s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    k0 = s * (qx * qz - qw * qy)  # third row of R: s3 (down) in body axes
    k1 = s * (qy * qz + qw * qx)
    k2 = 1.0 - s * (qx * qx + qy * qy)
    out[0] = ((1.0 - s * (qy * qy + qz * qz)) * v1 + s * (qx * qy - qw * qz) * v2
              + s * (qx * qz + qw * qy) * v3)
    out[1] = (s * (qx * qy + qw * qz) * v1 + (1.0 - s * (qx * qx + qz * qz)) * v2
              + s * (qy * qz - qw * qx) * v3)
    out[2] = k0 * v1 + k1 * v2 + k2 * v3
    out[3] = 0.5 * (-qx * w1 - qy * w2 - qz * w3)
    out[4] = 0.5 * (qw * w1 + qy * w3 - qz * w2)
    out[5] = 0.5 * (qw * w2 + qz * w1 - qx * w3)
    out[6] = 0.5 * (qw * w3 + qx * w2 - qy * w1)
    branch_acceleration(b, k0, k1, k2, y[7:13], sigma, branch, out[7:13])
