"""Time-optimal profiles along a kinematic motion (time-optimal path parameterization).

Along gamma(s) = gamma0 exp(s xi), s in [0, 1], flown forwards (s_dot >= 0), the generalized
force of :mod:`geoauv.motion` is

    sigma(s) = G xi s_ddot + (G nabla_xi xi + D |xi| xi) s_dot^2 - P(R(s)),

linear in (s_ddot, x = s_dot^2) for every s. The thrusters can make sigma iff
H sigma <= (1 - margin) h (:func:`geoauv.allocation.thrust_facets`, the allocation's null
space eliminated exactly). That is the canonical second-order constraint of TOPP-RA (Pham &
Pham 2018, the ``toppra`` package): its reachability analysis gives the fastest profile on a
grid of s, with constant s_ddot on each interval, the constraint enforced at both ends of every
interval ("interpolation" discretization; A and B are constant along the motion, only P(s)
varies). A linear damping L adds L xi s_dot = L xi sqrt(x), concave in x: it is bounded above
by its tangent at a guess x0 of each grid point's speed (and dropped where it helps), which
keeps the constraint linear and conservative; the guesses are refined twice, from the profile
without it (:data:`LINEAR_PASSES`). The result is piecewise quadratic in time, returned as a
:class:`geoauv.motion.PiecewiseProfile` (a scipy PPoly in u = t/T) and its duration T.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import toppra
from numpy.typing import NDArray
from toppra.constraint import DiscretizationType, LinearConstraint
from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate

from geoauv.allocation import Allocator
from geoauv.motion import KinematicMotion, MotionForce, PiecewiseProfile
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]
GRID = 100  # intervals of s
SAFETY = 1e-4  # share of each limit kept for the curvature of P(s) between grid points
X_MAX = 1e6  # 1/s^2: bound on s_dot^2 for the solver (never reached by a real motion)
LINEAR_PASSES = 2  # tangent refinements of the linear damping's bound (0: no linear damping)
TANGENT_FLOOR = 1e-4  # least tangent point, as a share of the largest (the ends are at rest)


class _ThrustConstraint(LinearConstraint):
    """a u + b x + c = v, F v <= g with a = G xi, b = G nabla + D|xi|xi, c = -P(s), F = H."""

    def __init__(self, force: MotionForce, allocator: Allocator, margin: float) -> None:
        super().__init__()
        self.force, self.allocator, self.margin = force, allocator, margin
        self.identical = True
        self.set_discretization_type(DiscretizationType.Interpolation)

    def compute_constraint_params(self, path: object, gridpoints: Array, *args: object,
                                  **kwargs: object) -> tuple:
        n = len(gridpoints)
        a = np.tile(self.force.g_xi, (n, 1))
        b = np.tile(self.force.g_nabla + self.force.drag, (n, 1))
        c = -self.force.restoring(gridpoints)
        g = (1.0 - self.margin) * (1.0 - SAFETY) * self.allocator.support
        xbound = np.tile([0.0, X_MAX], (n, 1))
        a, b, c, f, g, _, _ = canlinear_colloc_to_interpolate(
            a, b, c, self.allocator.facets, g, None, None, gridpoints, identical=True)
        return a, b, c, f, g, None, xbound  # toppra's order: ..., ubound, xbound


class _DampedThrustConstraint(_ThrustConstraint):
    """:class:`_ThrustConstraint` in facet space (F = I, g = 0) with the linear damping's
    H L xi sqrt(x) bounded by (H L xi)^+ (sqrt(x0)/2 + x / (2 sqrt(x0))) at each grid
    point's tangent point x0 (sqrt is concave: the tangent lies above it)."""

    def __init__(self, force: MotionForce, allocator: Allocator, margin: float,
                 tangent: Array) -> None:
        super().__init__(force, allocator, margin)
        self.tangent = tangent

    def compute_constraint_params(self, path: object, gridpoints: Array, *args: object,
                                  **kwargs: object) -> tuple:
        n, facets = len(gridpoints), self.allocator.facets
        push = np.maximum(facets @ self.force.linear, 0.0)  # (H L xi)^+
        root = np.sqrt(self.tangent)[:, None]
        a = np.tile(facets @ self.force.g_xi, (n, 1))
        b = np.tile(facets @ (self.force.g_nabla + self.force.drag), (n, 1)) + push / (2 * root)
        g = (1.0 - self.margin) * (1.0 - SAFETY) * self.allocator.support
        c = -self.force.restoring(gridpoints) @ facets.T + push * root / 2 - g
        xbound = np.tile([0.0, X_MAX], (n, 1))
        eye = np.eye(len(g))
        a, b, c, f, g, _, _ = canlinear_colloc_to_interpolate(
            a, b, c, eye, np.zeros(len(g)), None, None, gridpoints, identical=True)
        return a, b, c, f, g, None, xbound


def time_optimal(vehicle: Vehicle, motion: KinematicMotion, margin: float = 0.0,
                 grid: int = GRID, allocator: Allocator | None = None
                 ) -> tuple[PiecewiseProfile, float] | None:
    """The fastest rest-to-rest profile of ``motion`` inside the limits (each thruster keeping
    a share ``margin`` free) and its duration (s); None when no speed fits (the attitudes on
    the way, or at rest at either end, cannot be held, or the motion is not realizable)."""
    allocator = allocator or Allocator(vehicle)
    force = MotionForce(vehicle, motion)
    if np.any(allocator.load(-force.restoring([0.0, 1.0])) > 1.0 - margin):
        return None  # at rest before and after the motion the thrusters must hold it
    gridpoints = np.linspace(0.0, 1.0, grid + 1)
    x = _fastest(_ThrustConstraint(force, allocator, margin), gridpoints)
    for _ in range(LINEAR_PASSES if vehicle.has_linear_drag else 0):
        if x is None:
            return None
        tangent = np.maximum(x, TANGENT_FLOOR * max(float(x.max()), 1e-12))
        x = _fastest(_DampedThrustConstraint(force, allocator, margin, tangent), gridpoints)
    return None if x is None else _profile(gridpoints, x)


def _fastest(constraint: LinearConstraint, gridpoints: Array) -> Array | None:
    """s_dot^2 at the grid points of the fastest rest-to-rest profile (None: none exists)."""
    solver = toppra.algorithm.TOPPRA([constraint], _path(), gridpoints=gridpoints,
                                     solver_wrapper="seidel")
    _, sd, _ = solver.compute_parameterization(0.0, 0.0)
    if sd is None or not np.all(np.isfinite(sd)):
        return None
    return np.maximum(sd, 0.0) ** 2


@cache
def _path() -> toppra.SplineInterpolator:
    """The path handed to toppra: s itself on [0, 1] (the constraint carries the geometry)."""
    return toppra.SplineInterpolator([0.0, 1.0], [[0.0], [1.0]])


def _profile(s: Array, x: Array) -> tuple[PiecewiseProfile, float] | None:
    """The piecewise quadratic s(t) with s_dot^2 = x at the grid points, as p(u), and T.

    On interval i the path acceleration is constant, a_i = (x_{i+1} - x_i) / (2 ds), the time
    spent is 2 ds / (s_dot_i + s_dot_{i+1}), and s = s_i + s_dot_i tau + a_i tau^2 / 2.
    """
    sd = np.sqrt(x)
    ds = np.diff(s)
    if np.any(sd[:-1] + sd[1:] <= 0):
        return None
    dt = 2.0 * ds / (sd[:-1] + sd[1:])
    total = float(dt.sum())
    acc = np.diff(x) / (2.0 * ds)
    breaks = np.concatenate(([0.0], np.cumsum(dt))) / total
    breaks[-1] = 1.0
    coefficients = np.column_stack((0.5 * acc * total**2, sd[:-1] * total, s[:-1]))
    return PiecewiseProfile(breaks, coefficients), total
