"""Compiled core (numba) of :mod:`geoauv.simulate` and of the planned feedforward of
:mod:`geoauv.motion`: the same equations, in machine code.

* ``rhs``: dy/dt for y = (r, q, xi) (13 entries; inertial position in m with s3 down, unit
  quaternion (w, x, y, z), body twist (nu, Omega)), the coordinate form (2.2) exactly as
  :func:`geoauv.simulate.make_rhs` writes it.
* ``motion_force``: sigma(t) = G (s_ddot xi + s_dot^2 nabla_xi xi) + D |s_dot xi| s_dot xi - P(R(t))
  of one kinematic motion (eqs. 3.4, 3.5), with the profile s = p(t/T) as a piecewise
  polynomial and the SE(3) exponential of Rodrigues inline; ``applied_force`` adds the bounded
  allocation of :class:`geoauv.allocation.Allocator` (1-dimensional null space) and, for a
  truth vehicle other than the planning one, its thrusters (with their efficiencies).
* ``dop853``: the adaptive 8(5,3) Dormand-Prince method of :func:`scipy.integrate.solve_ivp`
  (same coefficients, error norm, step control, first step, dense output and terminal event),
  so that the two agree to round-off.
* ``hold``: classical RK4 with sub-steps under a force held constant over a command period
  (the zero-order hold of a command-rate closed loop).

Packed inputs (built by :mod:`geoauv.simulate` and :mod:`geoauv.motion`):

* vehicle ``veh`` (82): metric G row-major (36), G^-1 (36), drag D (6), W - B (N),
  moment arm sum W r_G - B r_B (N m, 3).
* forcing ``kind``: 0 constant sigma ``fp[:6]``; 1 table ``tab`` (rows t, sigma_1..6, linear,
  held at the ends); 2 a planned motion, ``fp`` laid out by :data:`MOTION_HEADER` and
  ``profile_breaks`` / ``profile_coefs`` (ascending powers of u - u_k per piece).

Every function is compiled once and cached on disk (``cache=True``).
"""

from __future__ import annotations

import os

import numpy as np
from numba import njit
from scipy.integrate._ivp import dop853_coefficients as _dop

VEH_SIZE = 82
WORK_SIZE = 128  # scratch of rhs: sigma, plan force, up to 116 thrusters
# Planned-motion forcing header: offsets in fp.
F_DURATION, F_TWIST, F_R0, F_GXI, F_GQUAD, F_WB, F_ARM = 0, 1, 7, 16, 22, 28, 29
F_N, F_HASNULL, F_T0, F_P0, F_DRAG = 32, 33, 35, 36, 39
MOTION_HEADER = 45
# Status codes of dop853.
OK, EVENT, STEP_TOO_SMALL, NOT_ALLOCATABLE = 0, 1, -1, -2
# Steps (tried) one dop853 call may take: STEP_BUDGET + STEP_BUDGET_PER_S per simulated second
# (the LAUV takes about 100 a second at rtol 1e-8): beyond, the step size has collapsed.
STEP_BUDGET, STEP_BUDGET_PER_S = 50_000, 20_000.0
SURFACE_Z = -1e-6  # the surface is reached 1 um above z = 0 (a plan may end at z = 0)
# The disturbance observer's responsiveness estimate (geoauv.control.disturbance, where they
# are explained; here because the compiled closed loop reads them as constants):
EXCESS_FORGETTING = 0.98  # per step: the responsiveness of the last ~50 steps (2.5 s at 20 Hz)
EXCESS_PRIOR = 10.0  # the least-squares variance of c at the start
EXCESS_SPREAD_MAX = 1e3  # its bound while nothing excites an axis
EXCESS_RANGE = (-0.9, 20.0)  # c: the vehicle responds 0.1 to 21 times as the model says

_N_STAGES = _dop.N_STAGES
_N_EXT = _dop.N_STAGES_EXTENDED
_A = np.ascontiguousarray(_dop.A)
_B = np.ascontiguousarray(_dop.B)
_C = np.ascontiguousarray(_dop.C)
_E3 = np.ascontiguousarray(_dop.E3)
_E5 = np.ascontiguousarray(_dop.E5)
_D = np.ascontiguousarray(_dop.D)
_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 10.0
_ERR_EXP = -1.0 / 8.0  # error estimator of order 7


@njit(cache=True, inline="always")
def _row(mat, off, a, b, c, d, e, f):
    """Row ``off // 6`` of a row-major 6x6 block times (a..f)."""
    return (mat[off] * a + mat[off + 1] * b + mat[off + 2] * c + mat[off + 3] * d
            + mat[off + 4] * e + mat[off + 5] * f)


@njit(cache=True)
def dynamics(y, veh, sigma, out):
    """Write dy/dt of y = (r, q, xi) under the body force sigma (N, N m) into out."""
    qw, qx, qy, qz = y[3], y[4], y[5], y[6]
    v1, v2, v3, w1, w2, w3 = y[7], y[8], y[9], y[10], y[11], y[12]
    s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    k0 = s * (qx * qz - qw * qy)  # third row of R: s3 (down) in body axes
    k1 = s * (qy * qz + qw * qx)
    k2 = 1.0 - s * (qx * qx + qy * qy)
    p1 = _row(veh, 0, v1, v2, v3, w1, w2, w3)
    p2 = _row(veh, 6, v1, v2, v3, w1, w2, w3)
    p3 = _row(veh, 12, v1, v2, v3, w1, w2, w3)
    h1 = _row(veh, 18, v1, v2, v3, w1, w2, w3)
    h2 = _row(veh, 24, v1, v2, v3, w1, w2, w3)
    h3 = _row(veh, 30, v1, v2, v3, w1, w2, w3)
    d1, d2, d3, d4, d5, d6 = veh[72], veh[73], veh[74], veh[75], veh[76], veh[77]
    wb, mx, my, mz = veh[78], veh[79], veh[80], veh[81]
    f1 = sigma[0] + p2 * w3 - p3 * w2 - d1 * abs(v1) * v1 + wb * k0
    f2 = sigma[1] + p3 * w1 - p1 * w3 - d2 * abs(v2) * v2 + wb * k1
    f3 = sigma[2] + p1 * w2 - p2 * w1 - d3 * abs(v3) * v3 + wb * k2
    f4 = sigma[3] + p2 * v3 - p3 * v2 + h2 * w3 - h3 * w2 - d4 * abs(w1) * w1 + my * k2 - mz * k1
    f5 = sigma[4] + p3 * v1 - p1 * v3 + h3 * w1 - h1 * w3 - d5 * abs(w2) * w2 + mz * k0 - mx * k2
    f6 = sigma[5] + p1 * v2 - p2 * v1 + h1 * w2 - h2 * w1 - d6 * abs(w3) * w3 + mx * k1 - my * k0
    out[0] = ((1.0 - s * (qy * qy + qz * qz)) * v1 + s * (qx * qy - qw * qz) * v2
              + s * (qx * qz + qw * qy) * v3)
    out[1] = (s * (qx * qy + qw * qz) * v1 + (1.0 - s * (qx * qx + qz * qz)) * v2
              + s * (qy * qz - qw * qx) * v3)
    out[2] = k0 * v1 + k1 * v2 + k2 * v3
    out[3] = 0.5 * (-qx * w1 - qy * w2 - qz * w3)
    out[4] = 0.5 * (qw * w1 + qy * w3 - qz * w2)
    out[5] = 0.5 * (qw * w2 + qz * w1 - qx * w3)
    out[6] = 0.5 * (qw * w3 + qx * w2 - qy * w1)
    for i in range(6):
        out[7 + i] = _row(veh, 36 + 6 * i, f1, f2, f3, f4, f5, f6)


@njit(cache=True)
def profile_eval(breaks, coefs, u):
    """p(u), p'(u), p''(u) of a piecewise polynomial (u clipped to [breaks[0], breaks[-1]])."""
    u = min(max(u, breaks[0]), breaks[-1])
    k = np.searchsorted(breaks, u, side="right") - 1
    k = min(max(k, 0), breaks.size - 2)
    x = u - breaks[k]
    deg = coefs.shape[1] - 1
    p, dp, ddp = coefs[k, deg], 0.0, 0.0
    for i in range(deg - 1, -1, -1):  # Horner for p and its first two derivatives
        ddp = ddp * x + 2.0 * dp
        dp = dp * x + p
        p = p * x + coefs[k, i]
    return p, dp, ddp


@njit(cache=True)
def _exp_coefficients(angle):
    """A = sin t / t, B = (1 - cos t)/t^2, C = (t - sin t)/t^3 (series near 0), as se3."""
    if angle < 1e-4:
        t2 = angle * angle
        return 1.0 - t2 / 6.0, 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0
    return (np.sin(angle) / angle, (1.0 - np.cos(angle)) / angle**2,
            (angle - np.sin(angle)) / angle**3)


@njit(cache=True)
def _progress(t, fp, breaks, coefs):
    """s, s_dot (1/s), s_ddot (1/s^2) of a motion at local time t (clipped to [0, T])."""
    dur = fp[F_DURATION]
    p, dp, ddp = profile_eval(breaks, coefs, min(max(t / dur, 0.0), 1.0))
    return p, dp / dur, ddp / dur**2


@njit(cache=True)
def motion_force(t, fp, breaks, coefs, out):
    """sigma(t) (N, N m) of a planned motion at local time t (s); writes out, returns s(t).

    The down axis in body axes is k = (R0 exp(s Omega))^T e3; with exp = I + A S + B S^2 and
    S^2 = w w^T - |w|^2 I (w = s Omega) its rows give k = r (1 - B|w|^2) + A r x w
    + B (r . w) w for the third row r of R0.
    """
    p, ds, dds = _progress(t, fp, breaks, coefs)
    wx, wy, wz = p * fp[F_TWIST + 3], p * fp[F_TWIST + 4], p * fp[F_TWIST + 5]
    th2 = wx * wx + wy * wy + wz * wz
    a, b, _ = _exp_coefficients(np.sqrt(th2))
    rx, ry, rz = fp[F_R0 + 6], fp[F_R0 + 7], fp[F_R0 + 8]
    rw = b * (rx * wx + ry * wy + rz * wz)
    diag = 1.0 - b * th2
    k0 = rx * diag + a * (ry * wz - rz * wy) + rw * wx
    k1 = ry * diag + a * (rz * wx - rx * wz) + rw * wy
    k2 = rz * diag + a * (rx * wy - ry * wx) + rw * wz
    wb, ax, ay, az = fp[F_WB], fp[F_ARM], fp[F_ARM + 1], fp[F_ARM + 2]
    g, q, d = fp[F_GXI:F_GXI + 6], fp[F_GQUAD:F_GQUAD + 6], fp[F_DRAG:F_DRAG + 6]
    ds2, dsa = ds * ds, ds * abs(ds)  # the drag needs s'|s'|: a profile may run backwards
    out[0] = dds * g[0] + ds2 * q[0] + dsa * d[0] - wb * k0
    out[1] = dds * g[1] + ds2 * q[1] + dsa * d[1] - wb * k1
    out[2] = dds * g[2] + ds2 * q[2] + dsa * d[2] - wb * k2
    out[3] = dds * g[3] + ds2 * q[3] + dsa * d[3] - (ay * k2 - az * k1)
    out[4] = dds * g[4] + ds2 * q[4] + dsa * d[4] - (az * k0 - ax * k2)
    out[5] = dds * g[5] + ds2 * q[5] + dsa * d[5] - (ax * k1 - ay * k0)
    return p


@njit(cache=True)
def motion_pose(t, fp, breaks, coefs, out):
    """4x4 pose start exp(s(t) xi) of a motion at local time t (the plan, for outputs)."""
    p, _, _ = _progress(t, fp, breaks, coefs)
    v = np.empty(3)
    w = np.empty(3)
    for i in range(3):
        v[i], w[i] = p * fp[F_TWIST + i], p * fp[F_TWIST + 3 + i]
    a, b, c = _exp_coefficients(np.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2))
    s = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    s2 = s @ s
    eye = np.eye(3)
    rot = eye + a * s + b * s2
    trans = (eye + b * s + c * s2) @ v
    r0 = fp[F_R0:F_R0 + 9].copy().reshape(3, 3)
    out[:3, :3] = r0 @ rot
    out[:3, 3] = r0 @ trans + fp[F_P0:F_P0 + 3]
    out[3, :3] = 0.0
    out[3, 3] = 1.0


@njit(cache=True)
def allocate(sigma, fp, u):
    """Bounded allocation u (N) of sigma as Allocator.bounded; False when out of limits."""
    n = int(fp[F_N])
    base = MOTION_HEADER
    pinv, null = fp[base:base + 6 * n], fp[base + 6 * n:base + 7 * n]
    low, high = fp[base + 7 * n:base + 8 * n], fp[base + 8 * n:base + 9 * n]
    inside = True
    for i in range(n):
        acc = 0.0
        for j in range(6):
            acc += pinv[6 * i + j] * sigma[j]
        u[i] = acc
        if acc < low[i] - 1e-12 or acc > high[i] + 1e-12:
            inside = False
    if inside:
        return True
    if fp[F_HASNULL] == 0.0:
        return False
    lo, hi = -np.inf, np.inf
    for i in range(n):
        if abs(null[i]) <= 1e-12:
            if u[i] > high[i] + 1e-12 or u[i] < low[i] - 1e-12:
                return False
            continue
        a, b = (low[i] - u[i]) / null[i], (high[i] - u[i]) / null[i]
        lo, hi = max(lo, min(a, b)), min(hi, max(a, b))
    if lo > hi:
        return False
    z = min(max(0.0, lo), hi)
    for i in range(n):
        u[i] += z * null[i]
    return True


@njit(cache=True)
def least_violation(fp, u):
    """Move u (n) along the null-space line to minimise max_i |u_i| / max(high_i, -low_i)
    (Allocator._least_violation's linear program, solved exactly: the optimum of this convex
    piecewise-linear function of one variable lies at a breakpoint; among optimal moves the
    one closest to 0)."""
    n = int(fp[F_N])
    base = MOTION_HEADER
    null = fp[base + 6 * n:base + 7 * n]
    low, high = fp[base + 7 * n:base + 8 * n], fp[base + 8 * n:base + 9 * n]
    a, b = np.empty(n), np.empty(n)
    for i in range(n):
        scale = max(high[i], -low[i])
        a[i], b[i] = u[i] / scale, null[i] / scale
    cands = [0.0]
    for i in range(n):
        if b[i] != 0.0:
            cands.append(-a[i] / b[i])
        for j in range(i + 1, n):
            for sgn in (1.0, -1.0):
                den = b[i] - sgn * b[j]
                if den != 0.0:
                    cands.append(-(a[i] - sgn * a[j]) / den)
    best, best_z = np.inf, 0.0
    for z in cands:
        worst = 0.0
        for i in range(n):
            worst = max(worst, abs(a[i] + b[i] * z))
        if worst < best * (1.0 - 1e-12) or (worst <= best * (1.0 + 1e-12)
                                             and abs(z) < abs(best_z)):
            best, best_z = min(best, worst), z
    for i in range(n):
        u[i] += best_z * null[i]


@njit(cache=True)
def applied_force(t, fp, breaks, coefs, out, work):
    """Force of the truth thrusters under the allocated plan at mission time t; False if the
    plan's force cannot be allocated within the planning vehicle's limits (work: scratch of
    6 + n)."""
    n = int(fp[F_N])
    sigma, u = work[:6], work[6:6 + n]
    motion_force(t - fp[F_T0], fp, breaks, coefs, sigma)
    ok = allocate(sigma, fp, u)
    base = MOTION_HEADER + 9 * n
    tt = fp[base:base + 6 * n]
    for i in range(6):
        acc = 0.0
        for j in range(n):
            acc += tt[n * i + j] * u[j]
        out[i] = acc
    return ok


@njit(cache=True)
def _interp_table(t, tab, out):
    m = tab.shape[0]
    if t <= tab[0, 0]:
        k, x = 0, 0.0
    elif t >= tab[m - 1, 0]:
        k, x = m - 2, 1.0
    else:
        k = np.searchsorted(tab[:, 0], t, side="right") - 1
        x = (t - tab[k, 0]) / (tab[k + 1, 0] - tab[k, 0])
    for i in range(6):
        a, b = tab[k, 1 + i], tab[k + 1, 1 + i]
        out[i] = a + x * (b - a) if x < 1.0 else b


@njit(cache=True)
def rhs(t, y, veh, kind, fp, breaks, coefs, tab, out, work):
    """dy/dt at t (work: scratch of WORK_SIZE); False when a planned force could not be
    allocated."""
    ok = True
    sigma = work[:6]
    if kind == 0:
        for i in range(6):
            sigma[i] = fp[i]
    elif kind == 1:
        _interp_table(t, tab, sigma)
    else:
        ok = applied_force(t, fp, breaks, coefs, sigma, work[6:])
    dynamics(y, veh, sigma, out)
    return ok


@njit(cache=True)
def _combine(y, K, a, s, h, out):
    """out = y + (sum_j<s a_j K_j) h, summed as scipy's rk_step does."""
    for i in range(y.size):
        acc = 0.0
        for j in range(s):
            acc += K[j, i] * a[j]
        out[i] = y[i] + acc * h


@njit(cache=True)
def _rms(x):
    acc = 0.0
    for v in x:
        acc += v * v
    return np.sqrt(acc / x.size)


@njit(cache=True)
def _dense(x, f_poly, y_old, out):
    """Dop853DenseOutput at x = (t - t_old)/h."""
    m = f_poly.shape[0]
    for k in range(y_old.size):
        acc = 0.0
        for i in range(m):
            acc += f_poly[m - 1 - i, k]
            acc *= x if i % 2 == 0 else 1.0 - x
        out[k] = acc + y_old[k]


@njit(cache=True)
def dop853(y0, t0, t1, t_eval, rtol, atol, stop_at_surface, veh, kind, fp, breaks, coefs, tab):
    """Integrate from (t0, y0) to t1 as solve_ivp(method='DOP853') does; sample at t_eval.

    Returns (samples (len(t_eval), 13), number of samples filled, status, t_event, y_event,
    rhs evaluations). With ``stop_at_surface`` the terminal event is y[2] = SURFACE_Z crossed
    going up.
    """
    n = y0.size
    sig = np.empty(WORK_SIZE)
    ys = np.empty((t_eval.size, n))
    y = y0.copy()
    t = t0
    f = np.empty(n)
    allok = rhs(t, y, veh, kind, fp, breaks, coefs, tab, f, sig)
    nfev = 1
    # select_initial_step (Hairer, Norsett, Wanner II.4), as scipy
    scale = atol + np.abs(y) * rtol
    d0, d1 = _rms(y / scale), _rms(f / scale)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, abs(t1 - t0))
    f1 = np.empty(n)
    rhs(t + h0, y + h0 * f, veh, kind, fp, breaks, coefs, tab, f1, sig)
    nfev += 1
    d2 = _rms((f1 - f) / scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    h_abs = min(100 * h0, h1, abs(t1 - t0))
    K = np.empty((_N_EXT, n))
    f_poly = np.empty((7, n))
    y_new = np.empty(n)
    tmp = np.empty(n)
    i_eval = np.searchsorted(t_eval, t0, side="left")
    count = 0
    status = OK
    t_event, y_event = np.nan, np.full(n, np.nan)
    # issue 24: the step size has collapsed when more steps are tried than any sane flight
    # needs (a stiff or nearly singular vehicle); STEP_TOO_SMALL then returns t in t_event
    max_steps = STEP_BUDGET + STEP_BUDGET_PER_S * abs(t1 - t0)
    steps = 0
    while t < t1:
        min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
        accepted, rejected = False, False
        h = 0.0
        while not accepted:
            steps += 1
            if h_abs < min_step or steps > max_steps:
                return ys, count, STEP_TOO_SMALL, t, y_event, nfev
            t_new = min(t + h_abs, t1)
            h = t_new - t
            h_abs = abs(h)
            K[0] = f
            for s in range(1, _N_STAGES):
                _combine(y, K, _A[s], s, h, tmp)
                allok &= rhs(t + _C[s] * h, tmp, veh, kind, fp, breaks, coefs, tab, K[s], sig)
            _combine(y, K, _B, _N_STAGES, h, y_new)
            allok &= rhs(t + h, y_new, veh, kind, fp, breaks, coefs, tab, K[_N_STAGES], sig)
            nfev += _N_STAGES
            e5 = 0.0
            e3 = 0.0
            for i in range(n):
                sc = atol + max(abs(y[i]), abs(y_new[i])) * rtol
                a5, a3 = 0.0, 0.0
                for j in range(_N_STAGES + 1):
                    a5 += K[j, i] * _E5[j]
                    a3 += K[j, i] * _E3[j]
                e5 += (a5 / sc) ** 2
                e3 += (a3 / sc) ** 2
            if e5 == 0.0 and e3 == 0.0:
                err = 0.0
            else:
                err = abs(h) * e5 / np.sqrt((e5 + 0.01 * e3) * n)
            if err < 1.0:
                factor = _MAX_FACTOR if err == 0.0 else min(_MAX_FACTOR,
                                                              _SAFETY * err ** _ERR_EXP)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
            else:
                h_abs *= max(_MIN_FACTOR, _SAFETY * err ** _ERR_EXP)
                rejected = True
        if not allok:
            return ys, count, NOT_ALLOCATABLE, t_event, y_event, nfev
        t_old, y_old = t, y.copy()
        f_new = K[_N_STAGES].copy()
        t, y = t_new, y_new.copy()
        hit = stop_at_surface and y_old[2] >= SURFACE_Z and y[2] <= SURFACE_Z
        i_new = np.searchsorted(t_eval, t, side="right")
        if i_new > i_eval or hit:
            _dense_poly(K, h, t_old, y_old, y, f_new, f_poly, veh, kind, fp, breaks, coefs, tab)
            nfev += _N_EXT - _N_STAGES - 1
        if hit:
            t_event = _surface_root(t_old, t, h, f_poly, y_old, tmp)
            _dense((t_event - t_old) / h, f_poly, y_old, y_event)
            i_new = np.searchsorted(t_eval, t_event, side="right")
            status = EVENT
        for i in range(i_eval, i_new):
            _dense((t_eval[i] - t_old) / h, f_poly, y_old, ys[count])
            count += 1
        i_eval = i_new
        if hit:
            break
        f = f_new
    return ys, count, status, t_event, y_event, nfev


@njit(cache=True)
def _dense_poly(K, h, t_old, y_old, y, f_new, f_poly, veh, kind, fp, breaks, coefs, tab):
    """The extra stages and the 7th-degree interpolant of the last step (scipy's F)."""
    n = y.size
    tmp, sig = np.empty(n), np.empty(WORK_SIZE)
    for s in range(_N_STAGES + 1, _N_EXT):
        _combine(y_old, K, _A[s], s, h, tmp)
        rhs(t_old + _C[s] * h, tmp, veh, kind, fp, breaks, coefs, tab, K[s], sig)
    for i in range(n):
        delta = y[i] - y_old[i]
        f_poly[0, i] = delta
        f_poly[1, i] = h * K[0, i] - delta
        f_poly[2, i] = 2.0 * delta - h * (f_new[i] + K[0, i])
        for r in range(4):
            acc = 0.0
            for j in range(_N_EXT):
                acc += K[j, i] * _D[r, j]
            f_poly[3 + r, i] = h * acc


@njit(cache=True)
def _surface_root(t_old, t, h, f_poly, y_old, tmp):
    """Time of z = SURFACE_Z on the step's interpolant (bisection to round-off)."""
    lo, hi = t_old, t
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            break
        _dense((mid - t_old) / h, f_poly, y_old, tmp)
        if tmp[2] > SURFACE_Z:
            lo = mid
        else:
            hi = mid
    return hi


@njit(cache=True)
def hold(y0, sigma, veh, dt, substeps):
    """State after dt (s) under sigma (N, N m) held constant: RK4 with ``substeps`` steps."""
    y = y0.copy()
    h = dt / substeps
    k1, k2, k3, k4, tmp = np.empty(13), np.empty(13), np.empty(13), np.empty(13), np.empty(13)
    for _ in range(substeps):
        dynamics(y, veh, sigma, k1)
        for i in range(13):
            tmp[i] = y[i] + 0.5 * h * k1[i]
        dynamics(tmp, veh, sigma, k2)
        for i in range(13):
            tmp[i] = y[i] + 0.5 * h * k2[i]
        dynamics(tmp, veh, sigma, k3)
        for i in range(13):
            tmp[i] = y[i] + h * k3[i]
        dynamics(tmp, veh, sigma, k4)
        for i in range(13):
            y[i] += (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return y


@njit(cache=True)
def motion_samples(times, fp, breaks, coefs, sigmas, poses):
    """sigma (rows) and the 4x4 pose at each local time of one motion (checks, outputs)."""
    for i in range(times.size):
        motion_force(times[i], fp, breaks, coefs, sigmas[i])
        motion_pose(times[i], fp, breaks, coefs, poses[i])


# ---- packing (Python side): from the project's objects to the arrays above -----------------

def reference_only() -> bool:
    """True when GEOAUV_REFERENCE=1 asks for the pure-Python reference path everywhere."""
    return os.environ.get("GEOAUV_REFERENCE", "") == "1"


def pack_vehicle(metric, drag, weight: float, buoyancy: float, cg, cb) -> np.ndarray:
    """The ``veh`` array of a vehicle: G, G^-1, D, W - B and W r_G - B r_B."""
    m = np.asarray(metric, dtype=float)
    arm = weight * np.asarray(cg, float) - buoyancy * np.asarray(cb, float)
    return np.concatenate((m.ravel(), np.linalg.inv(m).ravel(), np.asarray(drag, float),
                           [weight - buoyancy], arm))


PIECE_TOLERANCE = (1e-12, 1e-10, 1e-10)  # p, p', p'' relative to max(1, |value|)


def profile_pieces(profile, max_pieces: int = 4096):
    """(breaks, coefs) of a rest-to-rest profile p(u) on [0, 1] as a piecewise quintic.

    A piecewise-polynomial profile (``breaks`` and ``coefficients``, one row per interval,
    highest power first, as scipy's PPoly and the planner's time-optimal profiles hold them)
    is used as it is. Otherwise p is interpolated by quintic Hermite pieces from p, p', p''
    at equally spaced knots (exact for polynomials of degree <= 5, such as the cubic and the
    quintic), refined until p, p', p'' agree with the profile to :data:`PIECE_TOLERANCE` at
    seven points inside every piece (interpolating values, the derivatives lose accuracy as
    1e-16 / h^2: hence their looser bound). None when no refinement reaches it: the caller
    then keeps the reference path.
    """
    if hasattr(profile, "breaks") and hasattr(profile, "coefficients"):
        coefs = np.atleast_2d(np.asarray(profile.coefficients, dtype=float))[:, ::-1]
        return (np.ascontiguousarray(profile.breaks, dtype=float),
                np.ascontiguousarray(coefs))
    pieces = 1
    while pieces <= max_pieces:
        breaks = np.linspace(0.0, 1.0, pieces + 1)
        coefs = _hermite_quintic(breaks, *profile(breaks))
        inner = (breaks[:-1, None] + np.diff(breaks)[:, None] * np.linspace(0, 1, 9)[1:-1]).ravel()
        want = profile(inner)
        got = np.array([profile_eval(breaks, coefs, u) for u in inner]).T
        if all(np.all(np.abs(g - w) <= tol * np.maximum(1.0, np.abs(w)))
               for g, w, tol in zip(got, want, PIECE_TOLERANCE, strict=True)):
            return breaks, coefs
        pieces *= 2
    return None


def _hermite_quintic(breaks, p, dp, ddp) -> np.ndarray:
    """Coefficients (ascending powers of u - u_k) matching p, p', p'' at both ends of each piece."""
    h = np.diff(breaks)
    c0, c1, c2 = p[:-1], dp[:-1], ddp[:-1] / 2.0
    # remaining c3..c5 from the conditions at u_k + h
    r0 = p[1:] - (c0 + c1 * h + c2 * h**2)
    r1 = dp[1:] - (c1 + 2 * c2 * h)
    r2 = ddp[1:] - 2 * c2
    mat = np.stack([np.stack([h**3, h**4, h**5], -1), np.stack([3 * h**2, 4 * h**3, 5 * h**4], -1),
                    np.stack([6 * h, 12 * h**2, 20 * h**3], -1)], 1)
    c345 = np.linalg.solve(mat, np.stack([r0, r1, r2], -1)[..., None])[..., 0]
    return np.ascontiguousarray(np.column_stack((c0, c1, c2, c345)))


def pack_motion(duration: float, twist, start, g_xi, g_quad, drag, weight_minus_buoyancy: float,
                arm) -> np.ndarray:
    """The planned-motion header of ``fp`` (allocation blocks appended by pack_allocation):
    sigma = s'' g_xi + s'^2 g_quad + s'|s'| drag - P (eqs. 3.4, 3.5)."""
    head = np.zeros(MOTION_HEADER)
    head[F_DURATION] = duration
    head[F_TWIST:F_TWIST + 6] = twist
    head[F_R0:F_R0 + 9] = np.asarray(start[:3, :3], float).ravel()
    head[F_P0:F_P0 + 3] = start[:3, 3]
    head[F_GXI:F_GXI + 6] = g_xi
    head[F_GQUAD:F_GQUAD + 6] = g_quad
    head[F_DRAG:F_DRAG + 6] = drag
    head[F_WB] = weight_minus_buoyancy
    head[F_ARM:F_ARM + 3] = arm
    return head


def pack_allocation(head: np.ndarray, pinv, null, low, high, truth_matrix, t0: float):
    """fp of a planned flight: header, planning allocation, truth thrusters; None when the
    allocation's null space has more than one dimension (the reference path then)."""
    null = np.asarray(null, float)
    if null.ndim == 2 and null.shape[1] > 1:
        return None
    fp = head.copy()
    n = np.asarray(pinv).shape[0]
    fp[F_N], fp[F_T0] = n, t0
    fp[F_HASNULL] = float(null.size > 0)
    vec = null.ravel() if null.size else np.zeros(n)
    return np.concatenate((fp, np.asarray(pinv, float).ravel(), vec, low, high,
                           np.asarray(truth_matrix, float).ravel()))


# ---- closed loop at a command rate (geoauv.control.flight) ---------------------------------

@njit(cache=True)
def _quat_matrix(y):
    """Rotation matrix of the (normalised) quaternion y[3:7] (se3.quat_to_matrix)."""
    qw, qx, qy, qz = y[3], y[4], y[5], y[6]
    nq = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    qw, qx, qy, qz = qw / nq, qx / nq, qy / nq, qz / nq
    return np.array([[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz),
                      2 * (qx * qz + qw * qy)],
                     [2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz),
                      2 * (qy * qz - qw * qx)],
                     [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx),
                      1 - 2 * (qx * qx + qy * qy)]])


@njit(cache=True)
def _perturb(r, p, wiggle):
    """(R', p') of the pose (R, p) exp(wiggle), wiggle = (v, w) in body axes (se3.exp):
    R' = R exp(w^), p' = p + R (I + B S + C S^2) v (noise of the truth feedback)."""
    w = wiggle[3:6]
    a, b, c = _exp_coefficients(np.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2))
    s = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    s2 = s @ s
    eye = np.eye(3)
    return r @ (eye + a * s + b * s2), p + r @ ((eye + b * s + c * s2) @ wiggle[:3])


@njit(cache=True)
def _se3_log_error(gp, r, p, xi, twist_p, e):
    """e = (log(g_p^-1 g), xi - xi_p) of the pose g = (R, p) with body twist xi against the
    plan pose g_p and twist (geoauv.control.linearize.tracking_error); at a rotation by pi,
    one of its two logs (as se3.log)."""
    rp = np.ascontiguousarray(gp[:3, :3].T)
    rel = rp @ r
    prel = rp @ (p - gp[:3, 3])
    cos_angle = min(max((rel[0, 0] + rel[1, 1] + rel[2, 2] - 1.0) / 2.0, -1.0), 1.0)
    vee = np.array([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]])
    angle = np.arctan2(np.sqrt(vee @ vee) / 2.0, cos_angle)  # as se3.log: exact near pi
    if angle < 1e-4:
        w = vee / 2.0 * (1.0 + angle**2 / 6.0)
    elif np.pi - angle < 1e-3:  # se3.NEAR_PI: the axis from the symmetric part
        outer = (rel + rel.T - 2.0 * cos_angle * np.eye(3)) / (2.0 * (1.0 - cos_angle))
        k = np.argmax(np.diag(outer))
        w = outer[:, k] * (angle / np.sqrt(outer[k, k]))
        if w @ vee < 0.0:
            w = -w
    else:
        w = vee * angle / (2.0 * np.sin(angle))
    a, b, _ = _exp_coefficients(angle)
    s = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    v_inv = np.eye(3) - 0.5 * s
    if angle >= 1e-4:
        v_inv += (1.0 - a / (2.0 * b)) / angle**2 * (s @ s)
    else:
        v_inv += (s @ s) / 12.0
    e[:3] = v_inv @ prel
    e[3:6] = w
    for i in range(6):
        e[6 + i] = xi[i] - twist_p[i]


@njit(cache=True)
def _feedback_error(gp, y, wiggle, noisy, twist_p, e):
    """The tracking error the controller sees of the state y: its pose, times exp(wiggle)
    when ``noisy``, against the plan."""
    r, p = _quat_matrix(y), y[:3].copy()
    if noisy:
        r, p = _perturb(r, p, wiggle)
    _se3_log_error(gp, r, p, y[7:13], twist_p, e)


@njit(cache=True)
def _mat_vec(mat, x, out):
    """out = mat @ x for a 6 x n matrix (row sums in the order of the Python loop's @)."""
    for r in range(mat.shape[0]):
        acc = 0.0
        for j in range(x.size):
            acc += mat[r, j] * x[j]
        out[r] = acc


@njit(cache=True)
def _hold_piece(y, t0, t1, t_eval, sigma, veh, rtol, atol, seen, first):
    """Integrate from (t0, y) to t1 under sigma held (:func:`dop853`), the samples at t_eval
    written to seen[first:]; the state at t1, or None when the integration failed."""
    empty_b, empty_c, empty_tab = np.array([0.0, 1.0]), np.zeros((1, 6)), np.zeros((2, 7))
    t_all = np.empty(t_eval.size + 1)
    t_all[:t_eval.size] = t_eval
    t_all[t_eval.size] = t1
    ys, count, status, _, _, _ = dop853(y, t0, t1, t_all, rtol, atol, False, veh, 0, sigma,
                                        empty_b, empty_c, empty_tab)
    if status != OK or count != t_all.size:
        return False, y
    for j in range(t_eval.size):
        seen[first + j] = ys[j]
    return True, ys[t_eval.size].copy()


@njit(cache=True)
def _observe_disturbance(k, lag_steps, e_before, e, commands, feedforward, ad, bd, inverse,
                         drift, gain, state):
    """One step of :meth:`geoauv.control.disturbance.DisturbanceObserver.update` on all six
    axes, the same arithmetic: ``state`` rows d, c, the variance of c, the raw d and x of
    the step before, and (row 5, entry 0) whether that step is known. Returns the
    acceleration to cancel, d / (1 + c), in state row 6."""
    m = int(np.floor(lag_steps + 1e-9))
    late = lag_steps - m if lag_steps - m > 1e-9 else 0.0
    j = k - 1 - m
    if j < 0 or (late > 0.0 and j < 1):
        state[5, 0] = 0.0
        for a in range(6):
            state[6, a] = state[0, a] / (1.0 + state[1, a])
        return
    du = (1.0 - late) * (commands[j] - feedforward[j])
    if late > 0.0:
        du = du + late * (commands[j - 1] - feedforward[j - 1])
    else:
        du = du + 0.0
    predicted = (np.ascontiguousarray(ad[k - 1]) @ e_before
                 + np.ascontiguousarray(bd[k - 1]) @ du + drift[k - 1])
    inv = np.ascontiguousarray(inverse[k - 1])
    raw = inv @ (e[6:] - predicted[6:])
    x = inv @ (np.ascontiguousarray(bd[k - 1]) @ du)[6:]
    low, high = EXCESS_RANGE
    for a in range(6):
        if state[5, 0] != 0.0:
            y, phi = raw[a] - state[3, a], x[a] - state[4, a]
            p, c = state[2, a], state[1, a]
            den = EXCESS_FORGETTING + phi * phi * p
            c = c + p * phi * (y - c * phi) / den
            state[2, a] = min((p - p * p * phi * phi / den) / EXCESS_FORGETTING,
                              EXCESS_SPREAD_MAX)
            state[1, a] = min(max(c, low), high) * 1.0
        state[3, a], state[4, a] = raw[a], x[a]
        state[0, a] = state[0, a] + gain * ((raw[a] - state[1, a] * x[a]) * 1.0 - state[0, a])
        state[6, a] = state[0, a] / (1.0 + state[1, a])
    state[5, 0] = 1.0


@njit(cache=True)
def closed_loop(y0, t, dt, sub, lag, feedforward, seen_pose, seen_twist, gain, use_gain, alloc,
                model_matrix, truth_matrix, truth_low, truth_high, veh, rtol, atol, saturation,
                delays, wiggles, dob_ad, dob_bd, dob_inverse, dob_drift, metric, dob_gain):
    """Fly the command steps [t_k, t_k+1) of dt s: u_k = ff_k (- K_k e_k, with the
    disturbance observer's force -M d / (1 + c) and the rate feedback scaled by 1 / (1 + c),
    allocated and clipped to the model's limits, when ``use_gain``); the truth's thrusters
    deliver
    min(max(u_k, truth_low), truth_high) (times their efficiency, in ``truth_matrix``),
    arriving ``delays[k]`` s after t_k (jitter; the previous step's thrust is held until
    then), while the truth integrates (:func:`dop853`, sampled ``sub`` times a step). The
    error is that of the sample ``lag`` samples before t_k (latency), its pose times
    exp(wiggles[i]) when ``wiggles`` has rows (feedback noise), against the plan there
    (``seen_pose``/``seen_twist`` at sample times). The disturbance observer
    (:class:`geoauv.control.disturbance.DisturbanceObserver` on all six axes, gain
    ``dob_gain``, 0: off) predicts with ``dob_ad``/``dob_bd``, ``dob_drift`` and
    ``dob_inverse``.

    Returns (states (K+1, 13), commands (K, n), delivered (K, n), saturated (K,), status):
    status 0, or k + 1 when step k could not be computed here (a failed integration) and
    the caller must fly in Python. Out of limits, the allocation is
    :func:`least_violation`. A step is saturated when its command is at ``saturation`` of a
    model limit or its delivered thrust at ``saturation`` of a truth limit.
    """
    steps, n = feedforward.shape
    states = np.zeros((steps + 1, 13))
    seen = np.zeros((steps * sub + 1, 13))
    commands = np.zeros((steps, n))
    delivered = np.zeros((steps, n))
    saturated = np.zeros(steps, dtype=np.bool_)
    states[0] = y0
    seen[0] = y0
    y = y0.copy()
    e = np.empty(12)
    sigma = np.empty(6)
    held = np.zeros(6)  # the thrust arriving before the first command: none
    noisy = wiggles.shape[0] > 0
    low, high = alloc[MOTION_HEADER + 7 * n:MOTION_HEADER + 8 * n], \
        alloc[MOTION_HEADER + 8 * n:MOTION_HEADER + 9 * n]
    t_eval = np.empty(sub)
    dob = np.zeros((7, 6))  # the disturbance observer's state (_observe_disturbance)
    feedback, rate_feedback = np.empty(6), np.empty(6)
    dob[2] = EXCESS_PRIOR
    e_before = np.empty(12)
    for k in range(steps):
        u = feedforward[k].copy()
        if use_gain:
            i = max(0, k * sub - lag)
            _feedback_error(seen_pose[i], seen[i], wiggles[i] if noisy else e[:6], noisy,
                            seen_twist[i], e)
            if dob_gain > 0.0 and k > 0:
                _observe_disturbance(k, (k * sub - i) / sub, e_before, e, commands,
                                     feedforward, dob_ad, dob_bd, dob_inverse, dob_drift,
                                     dob_gain, dob)
            e_before[:] = e
            if dob_gain > 0.0:  # as control.flight._command
                k_pose = np.ascontiguousarray(gain[k][:, :6])
                k_rate = np.ascontiguousarray(gain[k][:, 6:])
                _mat_vec(model_matrix, u, sigma)
                _mat_vec(model_matrix, k_pose @ e[:6], feedback)
                _mat_vec(model_matrix, k_rate @ e[6:], rate_feedback)
                cancel = metric @ dob[6]
                for a in range(6):
                    scale = 1.0 / (1.0 + max(dob[1, a], 0.0))
                    sigma[a] = sigma[a] - (feedback[a] + rate_feedback[a] * scale) - cancel[a]
            else:
                du = np.ascontiguousarray(gain[k]) @ e
                for j in range(n):
                    u[j] -= du[j]
                _mat_vec(model_matrix, u, sigma)
            if not allocate(sigma, alloc, u) and alloc[F_HASNULL] != 0.0:
                least_violation(alloc, u)
            for j in range(n):
                u[j] = min(max(u[j], low[j]), high[j])
        commands[k] = u
        sat = False
        for j in range(n):
            delivered[k, j] = min(max(u[j], truth_low[j]), truth_high[j])
            if (u[j] >= saturation * high[j] or u[j] <= saturation * low[j]
                    or delivered[k, j] >= saturation * truth_high[j]
                    or delivered[k, j] <= saturation * truth_low[j]):
                sat = True
        saturated[k] = sat
        _mat_vec(truth_matrix, delivered[k], sigma)
        for j in range(sub):
            t_eval[j] = min(t[k] + dt * (j + 1) / sub, t[k + 1])
        t_arrive = min(t[k] + delays[k], t[k + 1])
        early = 0  # samples before the command arrives (under the held thrust)
        if t_arrive > t[k]:
            while early < sub and t_eval[early] <= t_arrive:
                early += 1
            ok, y = _hold_piece(y, t[k], t_arrive, t_eval[:early], held, veh, rtol, atol, seen,
                                k * sub + 1)
            if not ok:
                return states, commands, delivered, saturated, k + 1
        if t_arrive < t[k + 1]:
            ok, y = _hold_piece(y, t_arrive, t[k + 1], t_eval[early:], sigma, veh, rtol, atol,
                                seen, k * sub + 1 + early)
            if not ok:
                return states, commands, delivered, saturated, k + 1
        held[:] = sigma
        states[k + 1] = y
    return states, commands, delivered, saturated, 0
