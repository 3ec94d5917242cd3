"""Thrust allocation for the kernels: u = T^+ sigma, moved along a one-dimensional null space
of T into the thrust limits (:meth:`geoauv.allocation.Allocator.bounded`, whose linear
program beyond the limits :func:`least_violation` solves exactly).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

Array = NDArray[np.float64]
SLACK = 1e-12  # N: a thrust this far beyond a limit is inside


class Allocation(NamedTuple):
    """An allocator as the kernels read it (n thrusters)."""

    pinv: Array  # T^+ (n, 6)
    null: Array  # unit null-space vector of T (n,), zeros when has_null is False
    has_null: bool
    low: Array  # thrust limits (N, n)
    high: Array


def allocation(pinv, null, low, high) -> Allocation | None:
    """The :class:`Allocation` of an allocator's arrays; None when its null space has more
    than one dimension (the Python allocator, a quadratic program, is then used)."""
    null = np.asarray(null, float)
    if null.ndim == 2 and null.shape[1] > 1:
        return None
    n = np.asarray(pinv).shape[0]
    vec = null.ravel() if null.size else np.zeros(n)
    return Allocation(np.ascontiguousarray(pinv, dtype=float), np.ascontiguousarray(vec),
                      bool(null.size > 0), np.ascontiguousarray(low, dtype=float),
                      np.ascontiguousarray(high, dtype=float))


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


@njit(cache=True)
def least_violation(a, u):
    """Move u (n) along the null-space line to minimise max_i |u_i| / max(high_i, -low_i)
    (Allocator._least_violation's linear program, solved exactly: the optimum of this convex
    piecewise-linear function of one variable lies at a breakpoint; among optimal moves the
    one closest to 0)."""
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
