"""The Kalman filter on the tracking error e = (eta, delta) of LQR on onboard feedback (LQG),
compiled: prediction over a step (the nonlinear model's error under the thrust applied, by RK4; its
covariance by (Ad_k, Bd_k), strapdown on the gyro's axes), and correction by the raw sensors
(the accelerometer's direction of gravity less the model's own acceleration, the depth, the
gyro rates). The reasons and the noise levels are in :mod:`geoauv.control.observer`, whose
:class:`~geoauv.control.observer.ErrorObserver` calls these kernels.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from geoauv.core.allocation import mat_vec
from geoauv.core.integrator import hold, stiff_substeps
from geoauv.core.lie import (
    exp,
    hat3,
    matrix_quat,
    product,
    quat_matrix,
    rotation_exp,
    tracking_error,
)
from geoauv.core.onboard import GRAVITY
from geoauv.core.rigid_body import acceleration

Array = NDArray[np.float64]
ERROR = 12
ACCEL_GATE = 0.03  # |f - a| within 3 % of g: the rest is taken as gravity's direction
DIVERGED = 1e3  # an error estimate beyond this: the linear prediction carries on
MAX_SUBSTEPS = 200  # a stiffer prediction than this (a tumbling estimate): the linear one


class Kalman(NamedTuple):
    """The filter's models and noise levels over the command steps."""

    ad: Array  # Ad_k (K, 12, 12)
    bd: Array  # Bd_k (K, 12, n)
    rates: Array  # (3,) 1.0 on the body axes a gyro measures
    dt: float  # s, the command period
    process: Array  # W (12, 12), the process noise of a step
    sd: Array  # (gravity direction, depth m, rate rad/s) 1 sigma of the measurements


class KalmanState(NamedTuple):
    """The estimate and its covariance (arrays, changed in place)."""

    x: Array  # e (12)
    p: Array  # (12, 12)


def kalman_state() -> KalmanState:
    """No error, covariance 1e-6 on each component."""
    return KalmanState(np.zeros(ERROR), np.diag(np.full(ERROR, 1e-6)))


@njit(cache=True)
def own_acceleration(body, matrix, thrust, pose, twist, out):
    """a = nu_dot + Omega x nu (m/s^2, body axes) into out (3): what the model (``body``,
    thruster matrix ``matrix``) gives its centre of gravity at ``pose`` and body ``twist``
    under the thrusters' forces ``thrust`` (N), eq. (2.2); an accelerometer reads a - g R^T e3."""
    sigma, xi_dot = np.empty(6), np.empty(6)
    mat_vec(matrix, thrust, sigma)
    acceleration(body, pose[2, 0], pose[2, 1], pose[2, 2], twist, sigma, xi_dot)
    v, w = twist[:3], twist[3:]
    out[0] = xi_dot[0] + (w[1] * v[2] - w[2] * v[1])
    out[1] = xi_dot[1] + (w[2] * v[0] - w[0] * v[2])
    out[2] = xi_dot[2] + (w[0] * v[1] - w[1] * v[0])


@njit(cache=True)
def propagate(body, sigma, e, start, end, dt, out):
    """The error at the step's end, into out (12), of the state with error e at its start,
    flown for dt (s) by the model ``body`` under the body force ``sigma`` (N, N m) held;
    ``start`` and ``end`` the plan's (pose 4x4, body twist) there. Classical RK4
    (:func:`geoauv.core.integrator.hold`) with the substeps the drag's stiffness at the start
    asks for (:func:`geoauv.core.integrator.stiff_substeps`): the model is an estimator's, already
    approximate, and RK4's error over a step must only be small beside the filter's
    process noise (0.015 rad/s on a rate). False
    when e has diverged, the substeps exceed MAX_SUBSTEPS or the result is not finite (the
    linear prediction then carries on)."""
    for v in e:
        if not (np.isfinite(v) and abs(v) < DIVERGED):
            return False
    g = product(start[0], exp(e[:6]))
    y = np.empty(13)
    y[:3] = g[:3, 3]
    y[3:7] = matrix_quat(np.ascontiguousarray(g[:3, :3]))
    y[7:] = start[1] + e[6:]
    substeps = stiff_substeps(body, y[7:], dt)
    if substeps > MAX_SUBSTEPS:
        return False
    ys = hold(y, sigma, body, dt, substeps)
    for v in ys:
        if not np.isfinite(v):
            return False
    tracking_error(end[0], end[1], quat_matrix(ys[3:7]), ys[:3].copy(), ys[7:13].copy(), out)
    return True


@njit(cache=True)
def predict(kal, st, k, du, prior, has_prior, plan_rate):
    """From step k to k + 1 under the correction du (N) held over the step: the error the
    nonlinear model reaches (``prior``, when ``has_prior``) or the linear model's; the
    covariance by Ad_k. On a measured axis i the rate error is held and the attitude error
    integrates it (psi_dot = -Omega_p x psi + delta_Omega, ``plan_rate`` Omega_p rad/s)."""
    a = kal.ad[k].copy()
    e0 = st.x.copy()
    if has_prior:
        e = prior.copy()
    else:
        e = np.ascontiguousarray(kal.ad[k]) @ e0 + np.ascontiguousarray(kal.bd[k]) @ du
    dt = kal.dt
    psi = e0[3:6]
    turn = np.array([plan_rate[1] * psi[2] - plan_rate[2] * psi[1],
                     plan_rate[2] * psi[0] - plan_rate[0] * psi[2],
                     plan_rate[0] * psi[1] - plan_rate[1] * psi[0]]) * -dt
    skew = hat3(plan_rate)
    for i in range(3):
        if kal.rates[i] == 0.0:
            continue
        e[3 + i] = e0[3 + i] + turn[i] + dt * e0[9 + i]
        e[9 + i] = e0[9 + i]
        a[9 + i, :] = 0.0
        a[9 + i, 9 + i] = 1.0
        a[3 + i, :] = 0.0
        a[3 + i, 3:6] = -dt * skew[i]
        a[3 + i, 3 + i] += 1.0
        a[3 + i, 9 + i] = dt
    st.x[:] = e
    st.p[:, :] = a @ st.p @ a.T + kal.process


@njit(cache=True)
def correct(kal, st, plan_pose, plan_twist, depth, rates, force, accel):
    """Update with the measured depth (m), gyro rates (rad/s, body axes) and the
    accelerometer's specific force f (m/s^2), less the model's own acceleration ``accel``
    (:func:`own_acceleration`): the gravity direction -(f - a)/|f - a| while |f - a| is within
    ACCEL_GATE of g, the depth z - z_p = (R_p eta_t)_3, the rate errors delta_Omega,i."""
    gravity = force - accel
    norm = np.sqrt(gravity[0] ** 2 + gravity[1] ** 2 + gravity[2] ** 2)
    use_gravity = abs(norm - GRAVITY) <= ACCEL_GATE * GRAVITY
    measured = int(kal.rates.sum())
    rows = (3 if use_gravity else 0) + 1 + measured
    c, y, sd = np.zeros((rows, ERROR)), np.empty(rows), np.empty(rows)
    r = 0
    if use_gravity:
        turn = rotation_exp(st.x[3:6])  # k_est: the last row of R_p exp(psi^)
        k_est = np.empty(3)
        for j in range(3):
            k_est[j] = (plan_pose[2, 0] * turn[0, j] + plan_pose[2, 1] * turn[1, j]
                        + plan_pose[2, 2] * turn[2, j])
        c[:3, 3:6] = hat3(k_est)
        for i in range(3):
            y[i] = -gravity[i] / norm - k_est[i]
            sd[i] = kal.sd[0]
        r = 3
    c[r, :3] = plan_pose[2, :3]
    y[r] = depth - plan_pose[2, 3] - (c[r, 0] * st.x[0] + c[r, 1] * st.x[1] + c[r, 2] * st.x[2])
    sd[r] = kal.sd[1]
    for i in range(3):
        if kal.rates[i] != 0.0:
            r += 1
            c[r, 9 + i] = 1.0
            y[r] = rates[i] - plan_twist[3 + i] - st.x[9 + i]
            sd[r] = kal.sd[2]
    cp = np.zeros((rows, ERROR))  # C P (C is sparse: its non-zero entries only)
    for i in range(rows):
        for m in range(ERROR):
            if c[i, m] != 0.0:
                for j in range(ERROR):
                    cp[i, j] += c[i, m] * st.p[m, j]
    s = np.zeros((rows, rows))  # C P C^T + diag(sd^2)
    for i in range(rows):
        for m in range(ERROR):
            if c[i, m] != 0.0:
                for j in range(rows):
                    s[j, i] += cp[j, m] * c[i, m]
        s[i, i] += sd[i] * sd[i]
    gain_t = cp.copy()  # K^T = S^-1 C P
    spd_solve(s, gain_t)
    for j in range(ERROR):  # x + K y
        acc = 0.0
        for i in range(rows):
            acc += gain_t[i, j] * y[i]
        st.x[j] += acc
    p = st.p.copy()  # (I - K C) P = P - K (C P)
    for i in range(ERROR):
        for j in range(ERROR):
            for r in range(rows):
                p[i, j] -= gain_t[r, i] * cp[r, j]
    for i in range(ERROR):
        for j in range(ERROR):
            st.p[i, j] = 0.5 * (p[i, j] + p[j, i])


@njit(cache=True)
def spd_solve(s, b):
    """Solve s x = b for a symmetric positive-definite s (n, n), into b (n, m): Cholesky
    s = L L^T, then the two triangular solves (in scalars: n is at most 7 here)."""
    n = s.shape[0]
    low = np.zeros((n, n))
    for j in range(n):
        acc = s[j, j]
        for k in range(j):
            acc -= low[j, k] * low[j, k]
        low[j, j] = np.sqrt(acc)
        for i in range(j + 1, n):
            acc = s[i, j]
            for k in range(j):
                acc -= low[i, k] * low[j, k]
            low[i, j] = acc / low[j, j]
    for col in range(b.shape[1]):
        for i in range(n):
            acc = b[i, col]
            for k in range(i):
                acc -= low[i, k] * b[k, col]
            b[i, col] = acc / low[i, i]
        for i in range(n - 1, -1, -1):
            acc = b[i, col]
            for k in range(i + 1, n):
                acc -= low[k, i] * b[k, col]
            b[i, col] = acc / low[i, i]
