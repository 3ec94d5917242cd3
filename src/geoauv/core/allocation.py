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
