"""SE(3) in scalar arithmetic for the compiled core: Rodrigues' exp, the log, the rotation of
a quaternion and the tracking error e = (log(g_p^-1 g), xi - xi_p) of the controllers.

:mod:`geoauv.se3` is the array-level interface of the same functions (``se3.exp``,
``se3.log``, ``se3.quat_to_matrix`` call these).
"""

from __future__ import annotations

import numpy as np
from numba import njit

NEAR_PI = 1e-3  # rad: closer to pi, the log's axis comes from the symmetric part of R


@njit(cache=True)
def exp_coefficients(angle):
    """A = sin t / t, B = (1 - cos t)/t^2, C = (t - sin t)/t^3, by series near t = 0."""
    if angle < 1e-4:
        t2 = angle * angle
        return 1.0 - t2 / 6.0, 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0
    return (np.sin(angle) / angle, (1.0 - np.cos(angle)) / angle**2,
            (angle - np.sin(angle)) / angle**3)


@njit(cache=True, inline="always")
def matrix3(r0, r1, r2):
    """The 3x3 array of the rows r0, r1, r2 (3-tuples): numba builds np.array of nested lists
    through lists, about 250 ns against 40."""
    out = np.empty((3, 3))
    fill3(out, r0, r1, r2)
    return out


@njit(cache=True, inline="always")
def fill3(out, r0, r1, r2):
    """out (3x3) = the rows r0, r1, r2 (3-tuples), in place."""
    for j in range(3):
        out[0, j], out[1, j], out[2, j] = r0[j], r1[j], r2[j]


@njit(cache=True)
def hat3(w):
    """The skew matrix [w]x of a 3-vector."""
    return matrix3((0.0, -w[2], w[1]), (w[2], 0.0, -w[0]), (-w[1], w[0], 0.0))


@njit(cache=True)
def quat_matrix(q):
    """Rotation matrix of the quaternion q = (w, x, y, z), normalised first."""
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    nq = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    qw, qx, qy, qz = qw / nq, qx / nq, qy / nq, qz / nq
    return matrix3((1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)),
                   (2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)),
                   (2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)))


@njit(cache=True)
def quat_matrices(qs):
    """The rotation matrix (N, 3, 3) of each quaternion row of qs (N, 4)."""
    out = np.empty((qs.shape[0], 3, 3))
    for i in range(qs.shape[0]):
        out[i] = quat_matrix(qs[i])
    return out


@njit(cache=True)
def rodrigues(w, a, b):
    """I + a S + b S^2 (3x3) with S = [w]x, in scalars: S^2 = w w^T - |w|^2 I."""
    w0, w1, w2 = w[0], w[1], w[2]
    n2 = w0 * w0 + w1 * w1 + w2 * w2
    out = np.empty((3, 3))
    out[0, 0] = 1.0 + b * (w0 * w0 - n2)
    out[1, 1] = 1.0 + b * (w1 * w1 - n2)
    out[2, 2] = 1.0 + b * (w2 * w2 - n2)
    out[0, 1] = b * w0 * w1 - a * w2
    out[1, 0] = b * w0 * w1 + a * w2
    out[0, 2] = b * w0 * w2 + a * w1
    out[2, 0] = b * w0 * w2 - a * w1
    out[1, 2] = b * w1 * w2 - a * w0
    out[2, 1] = b * w1 * w2 + a * w0
    return out


@njit(cache=True)
def product(a, b):
    """The matrix product a b in scalar loops, for the kernels' 3x3 and 4x4 matrices (a BLAS
    call costs more than their arithmetic)."""
    out = np.empty((a.shape[0], b.shape[1]))
    for i in range(a.shape[0]):
        for j in range(b.shape[1]):
            acc = a[i, 0] * b[0, j]
            for k in range(1, a.shape[1]):
                acc += a[i, k] * b[k, j]
            out[i, j] = acc
    return out


@njit(cache=True)
def rotation_exp(w):
    """exp([w]x) in SO(3), 3x3: Rodrigues' R = I + A S + B S^2."""
    a, b, _ = exp_coefficients(np.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2))
    return rodrigues(w, a, b)


@njit(cache=True)
def exp(xi):
    """exp(hat(xi)) in SE(3), 4x4, xi = (v, w): R = I + A S + B S^2, p = (I + B S + C S^2) v."""
    w = xi[3:6]
    a, b, c = exp_coefficients(np.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2))
    rot, left = rodrigues(w, a, b), rodrigues(w, b, c)
    g = np.eye(4)
    g[:3, :3] = rot
    for i in range(3):
        g[i, 3] = left[i, 0] * xi[0] + left[i, 1] * xi[1] + left[i, 2] * xi[2]
    return g


@njit(cache=True)
def rotation_log(rel):
    """(w, angle) with exp(hat(w)) = rel, angle in [0, pi] (at exactly pi one of the two)."""
    cos_angle = min(max((rel[0, 0] + rel[1, 1] + rel[2, 2] - 1.0) / 2.0, -1.0), 1.0)
    vee = np.array([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]])
    angle = np.arctan2(np.sqrt(vee @ vee) / 2.0, cos_angle)  # exact near pi
    if angle < 1e-4:
        w = vee / 2.0 * (1.0 + angle**2 / 6.0)
    elif np.pi - angle < NEAR_PI:  # the axis from the symmetric part R + R^T
        outer = (rel + rel.T - 2.0 * cos_angle * np.eye(3)) / (2.0 * (1.0 - cos_angle))
        k = np.argmax(np.diag(outer))
        w = outer[:, k] * (angle / np.sqrt(outer[k, k]))
        if w @ vee < 0.0:
            w = -w
    else:
        w = vee * angle / (2.0 * np.sin(angle))
    return w, angle


@njit(cache=True)
def log_parts(rel, p):
    """The twist (v, w) of exp(hat(v, w)) = (rel, p), the inverse of :func:`exp`."""
    w, angle = rotation_log(rel)
    a, b, _ = exp_coefficients(angle)
    s = hat3(w)
    v_inv = np.eye(3) - 0.5 * s
    if angle >= 1e-4:
        v_inv += (1.0 - a / (2.0 * b)) / angle**2 * (s @ s)
    else:
        v_inv += (s @ s) / 12.0
    out = np.empty(6)
    out[:3] = v_inv @ p
    out[3:] = w
    return out


@njit(cache=True)
def log(g):
    """Twist xi (6) with exp(xi) = g (4x4)."""
    return log_parts(np.ascontiguousarray(g[:3, :3]), np.ascontiguousarray(g[:3, 3]))


@njit(cache=True)
def tracking_error(plan_pose, plan_twist, rot, position, twist, e):
    """e (12) = (log(g_p^-1 g), xi - xi_p) (m, rad, m/s, rad/s, body axes) of the pose
    g = (rot, position) with body twist ``twist`` against the plan's pose and twist."""
    rp = np.ascontiguousarray(plan_pose[:3, :3].T)
    e[:6] = log_parts(rp @ rot, rp @ (position - plan_pose[:3, 3]))
    for i in range(6):
        e[6 + i] = twist[i] - plan_twist[i]


@njit(cache=True)
def euler_matrix(phi, theta, psi):
    """R = Rz(psi) Ry(theta) Rx(phi), body to inertial, of the zyx Euler angles (rad)."""
    r0, r1, r2 = euler_rows(phi, theta, psi)
    return matrix3(r0, r1, r2)


@njit(cache=True, inline="always")
def euler_rows(phi, theta, psi):
    """The rows (3-tuples) of :func:`euler_matrix`, the product Rz Ry Rx written out."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    return ((cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf),
            (sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf),
            (-st, ct * sf, ct * cf))


@njit(cache=True)
def matrix_euler(rot):
    """The zyx Euler angles (phi, theta, psi) (rad) of R; theta in [-pi/2, pi/2]."""
    phi, theta, psi = euler_angles(rot)
    return np.array([phi, theta, psi])


@njit(cache=True, inline="always")
def euler_angles(rot):
    """:func:`matrix_euler` as a tuple."""
    theta = -np.arcsin(min(max(rot[2, 0], -1.0), 1.0))
    return np.arctan2(rot[2, 1], rot[2, 2]), theta, np.arctan2(rot[1, 0], rot[0, 0])


@njit(cache=True)
def euler_rate_matrix(phi, theta):
    """T(Theta) with (phi, theta, psi)_dot = T(Theta) Omega (zyx; singular at theta = +-pi/2)."""
    sp, cp, ct, tt = np.sin(phi), np.cos(phi), np.cos(theta), np.tan(theta)
    return matrix3((1.0, sp * tt, cp * tt), (0.0, cp, -sp), (0.0, sp / ct, cp / ct))


@njit(cache=True)
def matrix_quat(r):
    """The unit quaternion (w, x, y, z) with w >= 0 of a rotation matrix (Shepperd's method)."""
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    k = int(np.argmax(np.array([trace, r[0, 0], r[1, 1], r[2, 2]])))
    q = np.empty(4)
    if k == 0:
        w = 0.5 * np.sqrt(1.0 + trace)
        q[0], q[1], q[2], q[3] = w, r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]
        q[1:] /= 4.0 * w
    else:
        i, j, m = k - 1, k % 3, (k + 1) % 3
        v = np.zeros(3)
        v[i] = 0.5 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[m, m])
        v[j] = (r[j, i] + r[i, j]) / (4.0 * v[i])
        v[m] = (r[m, i] + r[i, m]) / (4.0 * v[i])
        q[0] = (r[m, j] - r[j, m]) / (4.0 * v[i])
        q[1:] = v
    return q if q[0] >= 0 else -q
