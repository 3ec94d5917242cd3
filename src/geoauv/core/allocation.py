"""Thrust allocation for the kernels: u = T^+ sigma, moved along a one- or two-dimensional
null space of T into the thrust limits (:meth:`geoauv.allocation.Allocator.bounded`, whose
linear program beyond the limits :func:`least_violation` solves exactly). A line (the LAUV:
six thrusters, rank 5) or a plane (the BlueROV2 Heavy: eight, rank 6) is solved exactly by
enumeration; a larger null space has no kernel (the Python allocator's programs).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from geoauv.core.arrays import kernel_array

Array = NDArray[np.float64]
SLACK = 1e-12  # N: a thrust this far beyond a limit is inside


class Allocation(NamedTuple):
    """An allocator as the kernels read it (n thrusters)."""

    pinv: Array  # T^+ (n, 6)
    null: Array  # unit null-space vector of T (n,), zeros when has_null is False
    has_null: bool
    low: Array  # thrust limits (N, n)
    high: Array
    null2: Array = np.zeros(0)  # second null-space vector (n,) of a plane; size 0: none


MAX_NULL = 2  # null-space dimensions the kernels solve


def allocation(pinv, null, low, high) -> Allocation | None:
    """The :class:`Allocation` of an allocator's arrays (``null`` n x k, orthonormal); None
    when its null space has more than :data:`MAX_NULL` dimensions (the Python allocator's
    programs are then used)."""
    null = np.asarray(null, float)
    null = null.reshape(null.shape[0], -1) if null.ndim == 2 else null.reshape(-1, 1)
    if null.shape[1] > MAX_NULL:
        return None
    n = np.asarray(pinv).shape[0]
    vec = kernel_array(null[:, 0]) if null.size else np.zeros(n)
    second = kernel_array(null[:, 1]) if null.shape[1] == 2 else np.zeros(0)
    return Allocation(kernel_array(pinv), vec, bool(null.size > 0), kernel_array(low),
                      kernel_array(high), second)


@njit(cache=True)
def allocate(sigma, a, u):
    """Bounded allocation u (N) of sigma, as Allocator.bounded; False when no point of the
    null-space line is within the limits (u is then T^+ sigma, or its move so far)."""
    n = a.low.size
    inside = True
    for i in range(n):
        acc = 0.0
        for j in range(6):
            acc += a.pinv[i, j] * sigma[j]
        u[i] = acc
        if acc < a.low[i] - SLACK or acc > a.high[i] + SLACK:
            inside = False
    if inside:
        return True
    if not a.has_null:
        return False
    if a.null2.size:
        return allocate_plane(a, u)
    lo, hi = -np.inf, np.inf
    for i in range(n):
        if abs(a.null[i]) <= SLACK:
            if u[i] > a.high[i] + SLACK or u[i] < a.low[i] - SLACK:
                return False
            continue
        p, q = (a.low[i] - u[i]) / a.null[i], (a.high[i] - u[i]) / a.null[i]
        lo, hi = max(lo, min(p, q)), min(hi, max(p, q))
    if lo > hi:
        return False
    z = min(max(0.0, lo), hi)
    for i in range(n):
        u[i] += z * a.null[i]
    return True


PLANE_SLACK = 1e-9  # N: the plane's vertices are computed, not given: this far out is inside


@njit(cache=True)
def _plane_rows(a, u, i):
    """Row i of the polygon {z : A z <= b} of the plane's allowed moves (2n rows: the upper
    limits, then the lower ones): A_i (two numbers) and b_i."""
    n = a.low.size
    k = i % n
    if i < n:
        return a.null[k], a.null2[k], a.high[k] - u[k]
    return -a.null[k], -a.null2[k], u[k] - a.low[k]


@njit(cache=True)
def _in_polygon(a, u, z0, z1):
    for i in range(2 * a.low.size):
        p, q, r = _plane_rows(a, u, i)
        if p * z0 + q * z1 > r + PLANE_SLACK:
            return False
    return True


@njit(cache=True)
def allocate_plane(a, u):
    """u moved by the least z in the null plane, u + z1 n1 + z2 n2, into the limits: the
    least-norm point of the polygon of allowed z lies on an edge (the foot of the
    perpendicular from 0 to its line) or at a vertex (two lines crossing); every candidate is
    tried, the feasible one nearest 0 kept. False (u unchanged) when the polygon is empty."""
    m = 2 * a.low.size
    best, b0, b1 = np.inf, 0.0, 0.0
    for i in range(m):
        p, q, r = _plane_rows(a, u, i)
        norm = p * p + q * q
        if norm <= SLACK:
            if r < -SLACK:
                return False  # a thruster the plane does not move is beyond its limit
            continue
        z0, z1 = r * p / norm, r * q / norm
        if z0 * z0 + z1 * z1 < best and _in_polygon(a, u, z0, z1):
            best, b0, b1 = z0 * z0 + z1 * z1, z0, z1
        for j in range(i + 1, m):
            s, t, w = _plane_rows(a, u, j)
            det = p * t - q * s
            if abs(det) <= 1e-12 * (norm + s * s + t * t):
                continue
            z0, z1 = (r * t - q * w) / det, (p * w - r * s) / det
            if z0 * z0 + z1 * z1 < best and _in_polygon(a, u, z0, z1):
                best, b0, b1 = z0 * z0 + z1 * z1, z0, z1
    if best == np.inf:
        return False
    for i in range(a.low.size):
        u[i] += b0 * a.null[i] + b1 * a.null2[i]
    return True


@njit(cache=True)
def _worst(p, q0, q1, z0, z1):
    """max_i |p_i + q0_i z0 + q1_i z1|: the largest thrust relative to its limit."""
    worst = 0.0
    for i in range(p.size):
        worst = max(worst, abs(p[i] + q0[i] * z0 + q1[i] * z1))
    return worst


@njit(cache=True)
def _least_violation_plane(a, u):
    """least_violation on a null plane: min over z of max_i |p_i + q_i . z| is a linear
    program in (z, t); its optimum is at a vertex where three of the 2n planes
    t = +-(p_i + q_i . z) meet (or at z = 0). Every triple is solved (2 x 2 after
    eliminating t), the least worst kept; among equals the one nearest 0."""
    n = a.low.size
    p, q0, q1 = np.empty(n), np.empty(n), np.empty(n)
    for i in range(n):
        scale = max(a.high[i], -a.low[i])
        p[i], q0[i], q1[i] = u[i] / scale, a.null[i] / scale, a.null2[i] / scale
    best, b0, b1 = _worst(p, q0, q1, 0.0, 0.0), 0.0, 0.0
    m = 2 * n
    for i in range(m):
        si = 1.0 if i < n else -1.0
        for j in range(i + 1, m):
            sj = 1.0 if j < n else -1.0
            for k in range(j + 1, m):
                sk = 1.0 if k < n else -1.0
                ii, jj, kk = i % n, j % n, k % n
                # si f_i = sj f_j = sk f_k: two equations in (z0, z1)
                a00 = si * q0[ii] - sj * q0[jj]
                a01 = si * q1[ii] - sj * q1[jj]
                c0 = sj * p[jj] - si * p[ii]
                a10 = si * q0[ii] - sk * q0[kk]
                a11 = si * q1[ii] - sk * q1[kk]
                c1 = sk * p[kk] - si * p[ii]
                det = a00 * a11 - a01 * a10
                if abs(det) <= 1e-12:
                    continue
                z0, z1 = (c0 * a11 - a01 * c1) / det, (a00 * c1 - c0 * a10) / det
                worst = _worst(p, q0, q1, z0, z1)
                if worst < best * (1.0 - 1e-12) or (worst <= best * (1.0 + 1e-12)
                                                     and z0 * z0 + z1 * z1 < b0 * b0 + b1 * b1):
                    best, b0, b1 = min(best, worst), z0, z1
    for i in range(n):
        u[i] += b0 * a.null[i] + b1 * a.null2[i]


@njit(cache=True)
def least_violation(a, u):
    """Move u (n) along the null-space line to minimise max_i |u_i| / max(high_i, -low_i)
    (Allocator._least_violation's linear program, solved exactly: the optimum of this convex
    piecewise-linear function of one variable lies at a breakpoint; among optimal moves the
    one closest to 0). A null plane: :func:`_least_violation_plane`."""
    if a.null2.size:
        _least_violation_plane(a, u)
        return
    n = a.low.size
    p, q = np.empty(n), np.empty(n)
    for i in range(n):
        scale = max(a.high[i], -a.low[i])
        p[i], q[i] = u[i] / scale, a.null[i] / scale
    cands = [0.0]
    for i in range(n):
        if q[i] != 0.0:
            cands.append(-p[i] / q[i])
        for j in range(i + 1, n):
            for sgn in (1.0, -1.0):
                den = q[i] - sgn * q[j]
                if den != 0.0:
                    cands.append(-(p[i] - sgn * p[j]) / den)
    best, best_z = np.inf, 0.0
    for z in cands:
        worst = 0.0
        for i in range(n):
            worst = max(worst, abs(p[i] + q[i] * z))
        if worst < best * (1.0 - 1e-12) or (worst <= best * (1.0 + 1e-12)
                                             and abs(z) < abs(best_z)):
            best, best_z = min(best, worst), z
    for i in range(n):
        u[i] += best_z * a.null[i]


@njit(cache=True)
def bounded(sigma, a, u):
    """u (N) for sigma within the limits where it can be, else the least violation of them
    (what a controller sends before clipping)."""
    if not allocate(sigma, a, u) and a.has_null:
        least_violation(a, u)


@njit(cache=True)
def mat_vec(mat, x, out):
    """out = mat @ x (rows summed left to right)."""
    for r in range(mat.shape[0]):
        acc = 0.0
        for j in range(x.size):
            acc += mat[r, j] * x[j]
        out[r] = acc


class Curves(NamedTuple):
    """Each thruster's motor curve, NXT power (-100..100) to thrust (N): thruster j's points
    are ``power[start[j]:start[j + 1]]``, ``thrust[...]`` (increasing powers)."""

    power: Array
    thrust: Array
    start: Array  # int64 (n + 1,)


def curves(thrusters) -> Curves:
    """The :class:`Curves` of a vehicle's thrusters (their ``motor.curve_power`` and
    ``motor.curve_thrust``)."""
    power = [np.asarray(t.motor.curve_power, dtype=float) for t in thrusters]
    thrust = [np.asarray(t.motor.curve_thrust, dtype=float) for t in thrusters]
    start = np.concatenate(([0], np.cumsum([p.size for p in power]))).astype(np.int64)
    return Curves(np.concatenate(power), np.concatenate(thrust), start)


@njit(cache=True)
def thrust_power(power, force, thrust):
    """The NXT power (a real number) for a thrust (N) on the curve (power, force): a
    positive thrust on the branch above a dead band (zero thrust over a range of powers), a
    negative one below it, zero thrust at power 0."""
    if thrust == 0.0:
        return 0.0
    up = thrust > 0.0
    edge = 0.0  # the dead band's edge on that side
    for i in range(power.size):
        if force[i] == 0.0 and (power[i] >= 0.0 if up else power[i] <= 0.0):
            edge = max(edge, power[i]) if up else min(edge, power[i])
    xs, ys = np.empty(power.size + 1), np.empty(power.size + 1)
    m = 0
    if up:
        xs[0], ys[0] = 0.0, edge
        m = 1
    for i in range(power.size):
        if (power[i] >= 0.0 and force[i] > 0.0) if up else (power[i] <= 0.0 and force[i] < 0.0):
            xs[m], ys[m] = force[i], power[i]
            m += 1
    if not up:
        xs[m], ys[m] = 0.0, edge
        m += 1
    return np.interp(thrust, xs[:m], ys[:m])


@njit(cache=True)
def whole_power(power, force, wanted):
    """The whole NXT power (-100..100) nearest the thrust ``wanted`` (N) through the curve,
    and the thrust (N) that power gives on it (zero inside the dead band)."""
    p = min(max(np.rint(thrust_power(power, force, wanted)), -100.0), 100.0)
    return int(p), np.interp(p, power, force)


@njit(cache=True)
def quantise(c, u, carried, powers):
    """Whole powers for the thrusts u (N) by error diffusion (each thruster's error carried
    to its next command in ``carried``); u becomes the thrust they give on the curves c."""
    for j in range(u.size):
        a, b = c.start[j], c.start[j + 1]
        wanted = u[j] + carried[j]
        powers[j], u[j] = whole_power(c.power[a:b], c.thrust[a:b], wanted)
        carried[j] = wanted - u[j]


@njit(cache=True)
def powers_thrust(c, powers, out):
    """The thrust (N) the whole powers give on the curves c."""
    for j in range(powers.size):
        a, b = c.start[j], c.start[j + 1]
        out[j] = np.interp(float(powers[j]), c.power[a:b], c.thrust[a:b])
