"""Integrators of y = (r, q, xi) (:func:`geoauv.core.rigid_body.dynamics`) for the kernels.

* :func:`dop853`: the adaptive 8(5,3) Dormand-Prince method of :func:`scipy.integrate.solve_ivp`
  (same coefficients, error norm, step control, first step, dense output and terminal event),
  so that the two agree to round-off; the optional terminal event is the surface, z =
  :data:`SURFACE_Z` crossed going up. With ``Tolerance.kinks`` it also steps to each zero of
  a twist component (the kink of the drag's |x| x, eq. 2.4) and takes the drag on one smooth
  branch between them (:func:`geoauv.core.rigid_body.drag`), as
  :func:`geoauv.simulate.integrate` does around scipy's DOP853 with ``kinks``.
* :func:`hold`: classical RK4 with sub-steps under a force held constant, and
  :func:`stiff_substeps`, how many the drag's stiffness asks for.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from scipy.integrate._ivp import dop853_coefficients as _dop

from geoauv.core.forcing import force_at
from geoauv.core.rigid_body import branch_dynamics, dynamics

WORK_SIZE = 128  # scratch of the forcing: sigma, plan force, up to 122 thrusters
# Status codes of dop853.
OK, EVENT, STEP_TOO_SMALL, NOT_ALLOCATABLE = 0, 1, -1, -2
# Steps (tried) one dop853 call may take: STEP_BUDGET + STEP_BUDGET_PER_S per simulated second
# (the LAUV takes about 100 a second at rtol 1e-8): beyond, the step size has collapsed.
STEP_BUDGET, STEP_BUDGET_PER_S = 50_000, 20_000.0
SURFACE_Z = -1e-6  # the surface is reached 1 um above z = 0 (a plan may end at z = 0)
# h lambda of RK4's substeps (stable down to -2.785 on the real axis): at 0.5 a decay is taken
# as 0.6068 a substep for exp(-0.5) = 0.6065; at 1.5 the filter's prediction of mission 3 was
# 1.3e-3 rad/s off DOP853's
RK4_STIFF = 0.5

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


class Tolerance(NamedTuple):
    """Relative and absolute tolerance of :func:`dop853` (scipy's rtol, atol), and whether it
    locates the drag's kinks (``kinks``: the step is cut where a twist component crosses zero,
    where |x| x is not smooth; without, the error control shrinks the steps there instead,
    rejecting many: about 40 % of an onboard flight's steps)."""

    rtol: float
    atol: float
    kinks: bool = False


@njit(cache=True, inline="always")
def _rhs(t, y, b, forcing, branch, out, work):
    """dy/dt at t under the forcing, the drag on ``branch`` (work: scratch of WORK_SIZE);
    False when a planned force could not be allocated."""
    sigma = work[:6]
    ok = force_at(t, forcing, sigma, work[6:])
    branch_dynamics(y, b, sigma, branch, out)
    return ok


@njit(cache=True)
def _branches(y, f, branch):
    """The branch of each twist component (the sign it has, or takes when it is zero: that of
    its rate f; +1 when both are zero)."""
    for j in range(6):
        x, rate = y[7 + j], f[7 + j]
        branch[j] = 1.0 if x > 0.0 or (x == 0.0 and rate >= 0.0) else -1.0


@njit(cache=True)
def _kink(t_old, t, h, f_poly, y_old, y, branch):
    """(time, component) of the first zero of a twist component that ends the step (at y)
    against its branch, on the step's interpolant (bisection to round-off); (t, -1): none."""
    first, t_kink = -1, t
    for j in range(6):
        c = 7 + j
        if y[c] * branch[j] >= 0.0:
            continue
        lo, hi = t_old, t
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if mid <= lo or mid >= hi:
                break
            if _dense_component((mid - t_old) / h, f_poly, y_old, c) * branch[j] > 0.0:
                lo = mid
            else:
                hi = mid
        if first < 0 or hi < t_kink:  # a zero at the step's very end is one too
            first, t_kink = j, hi
    return t_kink, first


@njit(cache=True)
def _combine(y, K, a, s, h, out):
    """out = y + (sum_j<s a_j K_j) h, summed as scipy's rk_step does (in the order j = 0, 1,
    ...; the loop over the components innermost, which the compiler vectorises). A zero a_j
    is skipped: a sum from +0 is the same number with or without its +-0 terms."""
    n = y.size
    for i in range(n):
        out[i] = 0.0
    for j in range(s):
        aj = a[j]
        if aj == 0.0:
            continue
        for i in range(n):
            out[i] += K[j, i] * aj
    for i in range(n):
        out[i] = y[i] + out[i] * h


@njit(cache=True)
def _scaled_rms(x, y, rtol, atol):
    """The root mean square of x_i / (atol + |y_i| rtol) (scipy's norm of x / scale)."""
    acc = 0.0
    for i in range(x.size):
        v = x[i] / (atol + abs(y[i]) * rtol)
        acc += v * v
    return np.sqrt(acc / x.size)


@njit(cache=True)
def _dense(x, f_poly, y_old, out):
    """Dop853DenseOutput at x = (t - t_old)/h."""
    m, n = f_poly.shape[0], y_old.size
    for k in range(n):
        out[k] = 0.0
    for i in range(m):
        row, factor = f_poly[m - 1 - i], x if i % 2 == 0 else 1.0 - x
        for k in range(n):
            out[k] = (out[k] + row[k]) * factor
    for k in range(n):
        out[k] += y_old[k]


@njit(cache=True)
def _dense_component(x, f_poly, y_old, k):
    """Component k of :func:`_dense` (the same sums)."""
    m, acc = f_poly.shape[0], 0.0
    for i in range(m):
        acc = (acc + f_poly[m - 1 - i, k]) * (x if i % 2 == 0 else 1.0 - x)
    return acc + y_old[k]


@njit(cache=True)
def dop853(y0, t0, t1, t_eval, tol, stop_at_surface, b, forcing):
    """Integrate from (t0, y0) to t1 as solve_ivp(method='DOP853') does; sample at t_eval.

    Returns (samples (len(t_eval), 13), number of samples filled, status, t_event, y_event,
    rhs evaluations). With ``stop_at_surface`` the terminal event is y[2] = SURFACE_Z crossed
    going up. With ``tol.kinks`` a step whose end has a twist component of the other sign
    than its branch (taken at t0 by :func:`_branches`) is cut at that zero (on its
    interpolant), the component's branch flips, and the integration goes on from there with
    the step size the error control proposed.
    """
    n = y0.size
    rtol, atol, kinks = tol.rtol, tol.atol, tol.kinks
    sig = np.empty(WORK_SIZE)
    ys = np.empty((t_eval.size, n))
    y = y0.copy()
    t = t0
    f = np.empty(n)
    branch = np.zeros(6)  # 0: |x| itself (no kinks located)
    allok = _rhs(t, y, b, forcing, branch, f, sig)
    nfev = 1
    if kinks:
        _branches(y, f, branch)  # the same rates: |x| = branch x, and drag 0 at x = 0
    K = np.empty((_N_EXT, n))
    f_poly = np.empty((7, n))
    y_new = np.empty(n)
    tmp = np.empty(n)
    a5, a3 = np.empty(n), np.empty(n)
    y_old = np.empty(n)
    # select_initial_step (Hairer, Norsett, Wanner II.4), as scipy
    d0, d1 = _scaled_rms(y, y, rtol, atol), _scaled_rms(f, y, rtol, atol)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, abs(t1 - t0))
    f1 = K[1]  # scratch until the first step
    for i in range(n):
        tmp[i] = y[i] + h0 * f[i]
    _rhs(t + h0, tmp, b, forcing, branch, f1, sig)
    nfev += 1
    for i in range(n):
        a5[i] = f1[i] - f[i]
    d2 = _scaled_rms(a5, y, rtol, atol) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    h_abs = min(100 * h0, h1, abs(t1 - t0))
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
                allok &= _rhs(t + _C[s] * h, tmp, b, forcing, branch, K[s], sig)
            _combine(y, K, _B, _N_STAGES, h, y_new)
            allok &= _rhs(t + h, y_new, b, forcing, branch, K[_N_STAGES], sig)
            nfev += _N_STAGES
            _error_sums(K, y, y_new, rtol, atol, a5, a3)
            e5 = 0.0
            e3 = 0.0
            for i in range(n):
                sc = atol + max(abs(y[i]), abs(y_new[i])) * rtol
                e5 += (a5[i] / sc) ** 2
                e3 += (a3[i] / sc) ** 2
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
        t_old, t = t, t_new
        y_old[:] = y
        y[:] = y_new
        f_new = K[_N_STAGES]  # the last stage: the dense output's stages come after it
        crossed = kinks and _crossed(y, branch)
        hit = stop_at_surface and y_old[2] >= SURFACE_Z and y[2] <= SURFACE_Z
        i_new = np.searchsorted(t_eval, t, side="right")
        if i_new > i_eval or hit or crossed:
            _dense_poly(K, (h, t_old), y_old, y, f_new, f_poly, (b, forcing, branch), (tmp, sig))
            nfev += _N_EXT - _N_STAGES - 1
        if crossed:  # the step ends at the first zero, on the other branch from there
            t, j = _kink(t_old, t, h, f_poly, y_old, y, branch)
            _dense((t - t_old) / h, f_poly, y_old, y)
            branch[j] = -branch[j]
            _rhs(t, y, b, forcing, branch, f_new, sig)
            nfev += 1
            hit = stop_at_surface and y_old[2] >= SURFACE_Z and y[2] <= SURFACE_Z
            i_new = np.searchsorted(t_eval, t, side="right")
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
        f[:] = f_new
    return ys, count, status, t_event, y_event, nfev


@njit(cache=True)
def _error_sums(K, y, y_new, rtol, atol, a5, a3):
    """The 5th- and 3rd-order error estimates sum_j E_j K_j of each component into a5, a3
    (summed in the order j = 0, 1, ...; zero terms skipped, as in :func:`_combine`)."""
    n = y.size
    for i in range(n):
        a5[i], a3[i] = 0.0, 0.0
    for j in range(_N_STAGES + 1):
        e5, e3 = _E5[j], _E3[j]
        if e5 == 0.0 and e3 == 0.0:
            continue
        for i in range(n):
            a5[i] += K[j, i] * e5
            a3[i] += K[j, i] * e3


@njit(cache=True)
def _crossed(y, branch):
    """Whether a twist component of y has the other sign than its branch."""
    for j in range(6):
        if y[7 + j] * branch[j] < 0.0:
            return True
    return False


@njit(cache=True)
def _dense_poly(K, step, y_old, y, f_new, f_poly, rhs, scratch):
    """The extra stages and the 7th-degree interpolant of the last step (scipy's F); step =
    (h, t_old), rhs = (body, forcing, branch) of :func:`_rhs`; scratch = (n, WORK_SIZE)."""
    n = y.size
    h, t_old = step
    b, forcing, branch = rhs
    tmp, sig = scratch
    for s in range(_N_STAGES + 1, _N_EXT):
        _combine(y_old, K, _A[s], s, h, tmp)
        _rhs(t_old + _C[s] * h, tmp, b, forcing, branch, K[s], sig)
    for i in range(n):
        delta = y[i] - y_old[i]
        f_poly[0, i] = delta
        f_poly[1, i] = h * K[0, i] - delta
        f_poly[2, i] = 2.0 * delta - h * (f_new[i] + K[0, i])
    for r in range(4):
        acc = f_poly[3 + r]
        for i in range(n):
            acc[i] = 0.0
        for j in range(_N_EXT):
            d = _D[r, j]
            if d == 0.0:  # skipped, as in _combine
                continue
            for i in range(n):
                acc[i] += K[j, i] * d
        for i in range(n):
            acc[i] *= h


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
def hold(y0, sigma, b, dt, substeps):
    """State after dt (s) under sigma (N, N m) held constant: RK4 with ``substeps`` steps."""
    y = y0.copy()
    h = dt / substeps
    k1, k2, k3, k4, tmp = np.empty(13), np.empty(13), np.empty(13), np.empty(13), np.empty(13)
    for _ in range(substeps):
        dynamics(y, b, sigma, k1)
        for i in range(13):
            tmp[i] = y[i] + 0.5 * h * k1[i]
        dynamics(tmp, b, sigma, k2)
        for i in range(13):
            tmp[i] = y[i] + 0.5 * h * k2[i]
        dynamics(tmp, b, sigma, k3)
        for i in range(13):
            tmp[i] = y[i] + h * k3[i]
        dynamics(tmp, b, sigma, k4)
        for i in range(13):
            y[i] += (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return y


@njit(cache=True)
def stiff_substeps(b, xi, dt):
    """RK4 substeps over dt (s) that keep h lambda <= RK4_STIFF at the body twist xi: lambda
    bounded by the row sums of |G^-1| diag(2 D |xi| + L), the drag's Jacobian (eq. 2.4; on
    mission 3 the LAUV's largest decay rate is about 150 /s)."""
    lam = 0.0
    for i in range(6):
        row = 0.0
        for j in range(6):
            row += abs(b.metric_inv[i][j]) * (2.0 * abs(b.drag[j] * xi[j]) + abs(b.linear[j]))
        lam = max(lam, row)
    return max(1, int(np.ceil(dt * lam / RK4_STIFF)))
