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
from geoauv.core.laws import EXCESS_RANGE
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
from geoauv.core.rigid_body import Body, acceleration

Array = NDArray[np.float64]
ERROR = 12
ACCEL_GATE = 0.03  # |f - a| within 3 % of g: the rest is taken as gravity's direction
DIVERGED = 1e3  # an error estimate beyond this: the linear prediction carries on
MAX_SUBSTEPS = 200  # a stiffer prediction than this (a tumbling estimate): the linear one
FILTER_DRAG_RANGE = (-2.0, 2.0)  # s of the filter: 1 - (1 + c) D_vehicle / D_model


class Kalman(NamedTuple):
    """The filter's models and noise levels over the command steps (the fixed settings as
    tuples of floats: numba passes them by value, with no reference count)."""

    ad: Array  # Ad_k (K, 12, 12)
    bd: Array  # Bd_k (K, 12, n)
    rates: tuple[float, float, float]  # 1.0 on the body axes a gyro measures
    dt: float  # s, the command period
    process: Array  # W (12, 12), the process noise of a step
    sd: tuple[float, float, float]  # (gravity direction, depth m, rate rad/s) 1 sigma of the
    # measurements
    learn: Array = np.zeros(3)  # (3,) 1.0 on the rotation axes whose responsiveness c the
    # filter learns (:func:`predict`; zeros: none, the filter of the model alone)
    excess_walk: float = 0.0  # the variance a step adds to each learnt c (a random walk)


class KalmanState(NamedTuple):
    """The estimate and its covariance (arrays, changed in place); with learnt
    responsiveness (``Kalman.learn``) the joint covariance of (e, c) in three blocks."""

    x: Array  # e (12)
    p: Array  # (12, 12)
    excess: Array = np.zeros(6)  # (c, s) (3 + 3) per rotation axis: the vehicle's rate
    # changes by c times the model's drive and s times the feedforward's drag beyond the
    # model's change (:func:`_responsive`; 0 and not learnt off ``Kalman.learn``)
    p_xc: Array = np.zeros((ERROR, 6))  # the covariance of e and (c, s)
    p_cc: Array = np.zeros((6, 6))  # the covariance of (c, s)


def kalman_state(learn: Array | None = None, prior: tuple[float, float] = (0.0, 0.0),
                 share: float = 0.0) -> KalmanState:
    """No error, covariance 1e-6 on each component; c = 0 and s = ``share`` with variances
    ``prior`` on the rotation axes ``learn`` (3, 1.0 where learnt; None: none)."""
    mask = np.zeros(3) if learn is None else np.asarray(learn, dtype=float)
    spread = np.concatenate((prior[0] * mask, prior[1] * mask))
    return KalmanState(np.zeros(ERROR), np.diag(np.full(ERROR, 1e-6)),
                       np.concatenate((np.zeros(3), share * mask)), np.zeros((ERROR, 6)),
                       np.diag(spread))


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
def predict(kal, st, k, du, prior, has_prior, plan_rate, learnt):
    """From step k to k + 1 under the correction du (N) held over the step: the error the
    nonlinear model reaches (``prior``, when ``has_prior``) or the linear model's; the
    covariance by Ad_k. On a measured axis i the rate error is held and the attitude error
    integrates it (psi_dot = -Omega_p x psi + delta_Omega, ``plan_rate`` Omega_p rad/s).
    On an axis whose responsiveness c is learnt (``kal.learn``) the body rate changes by
    c w + s v beyond the model's change, and the model's drag does not damp the error's own
    rate (u of it is given back), ``learnt`` = (w, v, u) (3 + 3 + 3, rad/s,
    :func:`responses`) (:func:`_responsive`)."""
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
    if kal.learn.sum() > 0.0:
        _responsive(kal, st, e, a, learnt)
    else:
        st.p[:, :] = a @ st.p @ a.T + kal.process
    st.x[:] = e


@njit(cache=True)
def undragged(body):
    """``body`` without its rotational quadratic drag (its linear damping kept): the model a
    learnt drag share s = 1 scales the prediction to (:func:`responses`)."""
    d = body.drag
    return Body(body.metric, body.metric_inv, (d[0], d[1], d[2], 0.0, 0.0, 0.0), body.linear,
                body.weight_minus_buoyancy, body.arm)


@njit(cache=True)
def responses(body, sigma, e, start, end, dt, prior, out):
    """The regressors of the learnt responsiveness and drag share over a step, into out (9):
    (w, v, u) per rotation axis, rad/s. The state with error e at ``start`` is flown for dt
    (s) under ``sigma`` (N, N m) by the model ``body`` without its rotational drag
    (:func:`undragged`, :func:`propagate`): w is the body rate change it reaches, eq. (2.2)
    without the drag -- the thrust, the restoring moment and the Coriolis and Munk terms,
    which a vehicle of inertia J / (1 + c) answers 1 + c times. v is the rate the model's
    drag takes off the plan's own rates over the step, dt G^-1 (D |Omega_p| Omega_p) (the
    mean of its two ends), which a vehicle with drag share s = 1 - (1 + c) D_vehicle /
    D_model keeps s of: the drag on the feedforward's rates that it need not balance. v
    is the plan's, known before the flight, not the estimate's: the drag at the estimated
    rate carries the estimate's own error (errors in the variables), and on the route's heave
    that error, as large as the rate, drove pitch's s from 1.9 to -0.9 before its pitch
    ramp (docs/control.md). u = e_free - ``prior`` - v is the rest of what the drag took
    off (``prior`` the flight with the drag): the damping of the error's own rates, which
    the filter gives back (:func:`_responsive`). False (out zero) when the flight without
    the drag declines."""
    free = np.empty(ERROR)
    out[:] = 0.0
    if not propagate(undragged(body), sigma, e, start, end, dt, free):
        return False
    drag = np.zeros(3)  # D |Omega_p| Omega_p, the mean of the step's two ends (N m)
    for j in range(3):
        a, b = start[1][3 + j], end[1][3 + j]
        drag[j] = 0.5 * body.drag[3 + j] * (abs(a) * a + abs(b) * b)
    for i in range(3):
        out[i] = free[9 + i] - e[9 + i] + end[1][3 + i] - start[1][3 + i]
        taken = 0.0
        for j in range(3):
            taken += body.metric_inv[3 + i][3 + j] * drag[j]
        out[3 + i] = dt * taken
        out[6 + i] = free[9 + i] - prior[9 + i] - out[3 + i]
    return True


@njit(cache=True)
def _responsive(kal, st, e, a, learnt):
    """The prediction e (12, the model's, changed in place) and the joint covariance of
    (e, c, s) over a step, ``a`` (12, 12) the model's Jacobian. On each axis i learnt the
    body rate changes by c_i w_i + s_i v_i beyond the model's change and keeps what the
    model's drag took off the error's own rate, ``learnt`` = (w, v, u) (:func:`responses`):
    w_i the model's rate change without its drag (rad/s), which an inertia J / (1 + c)
    makes 1 + c times; v_i the rate the model's drag takes off the plan's rates, which a
    vehicle with s = 1 - (1 + c) D_vehicle / D_model keeps; u_i the damping of the error's
    rate by the model's drag, which the vehicle (D_vehicle a thousandth of D_model on
    lauv-as-built) does not have and the filter's covariance (Ad_k,
    :data:`geoauv.control.lqr.DESIGN_ROTATIONAL_DRAG` 0) does not count on. So
    e_9+i += u_i + c_i w_i + s_i v_i and the attitude
    error, the rate's integral, half that times dt. F_c (12, 6) holds the regressors; then
    P_xx <- a P_xx a^T + a P_xc F_c^T + F_c P_cx a^T + F_c P_cc F_c^T + W,
    P_xc <- a P_xc + F_c P_cc, P_cc <- P_cc + ``kal.excess_walk`` on c."""
    dt = kal.dt
    f_c = np.zeros((ERROR, 6))
    for i in range(3):
        if kal.learn[i] == 0.0:
            continue
        w, v = learnt[0][i], learnt[1][i]
        push = learnt[2][i] + st.excess[i] * w + st.excess[3 + i] * v
        e[9 + i] += push
        e[3 + i] += 0.5 * dt * push
        f_c[9 + i, i], f_c[9 + i, 3 + i] = w, v
        f_c[3 + i, i], f_c[3 + i, 3 + i] = 0.5 * dt * w, 0.5 * dt * v
    cross = a @ st.p_xc
    p_xc = cross + f_c @ st.p_cc
    st.p[:, :] = (a @ st.p @ a.T + cross @ f_c.T + f_c @ cross.T + f_c @ st.p_cc @ f_c.T
                  + kal.process)
    st.p_xc[:, :] = p_xc
    for i in range(3):
        st.p_cc[i, i] += kal.excess_walk * kal.learn[i]


@njit(cache=True)
def correct(kal, st, plan_pose, plan_twist, depth, rates, force, accel):
    """Update with the measured depth (m), gyro rates (rad/s, body axes) and the
    accelerometer's specific force f (m/s^2), less the model's own acceleration ``accel``
    (:func:`own_acceleration`): the gravity direction -(f - a)/|f - a| while |f - a| is within
    ACCEL_GATE of g, the depth z - z_p = (R_p eta_t)_3, the rate errors delta_Omega,i."""
    gravity = force - accel
    norm = np.sqrt(gravity[0] ** 2 + gravity[1] ** 2 + gravity[2] ** 2)
    use_gravity = abs(norm - GRAVITY) <= ACCEL_GATE * GRAVITY
    measured = int(kal.rates[0] + kal.rates[1] + kal.rates[2])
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
    if kal.learn.sum() > 0.0:
        _correct_excess(kal, st, c, s, gain_t, y)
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
def _correct_excess(kal, st, c, s, gain_t, y):
    """The learnt responsiveness c's share of a correction (before the error's own, whose
    covariance it reads): the measurements do not read c, so its gain is
    K_c = P_cx C^T S^-1 (``s`` = S, ``c`` = C, ``y`` the innovation); c += K_c y within
    EXCESS_RANGE on the axes learnt, P_cc -= K_c C P_xc, P_xc -= K_x C P_xc (``gain_t`` =
    K_x^T)."""
    rows = y.size
    cpc = c @ st.p_xc  # C P_xc (rows, 6)
    gain_c = cpc.copy()  # K_c^T = S^-1 C P_xc
    spd_solve(s, gain_c)
    for i in range(6):
        if kal.learn[i % 3] == 0.0:
            continue
        acc = 0.0
        for r in range(rows):
            acc += gain_c[r, i] * y[r]
        low, high = EXCESS_RANGE if i < 3 else FILTER_DRAG_RANGE
        st.excess[i] = min(max(st.excess[i] + acc, low), high)
    p_cc = st.p_cc - gain_c.T @ cpc
    st.p_cc[:, :] = 0.5 * (p_cc + p_cc.T)
    st.p_xc[:, :] = st.p_xc - gain_t.T @ cpc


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
