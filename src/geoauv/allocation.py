"""Thruster allocation: from body generalized forces sigma to thruster forces u (N).

sigma = T u with T the 6 x n thruster matrix of :attr:`geoauv.vehicle.Vehicle.thruster_matrix`
(column k = [d_k; r_k x d_k], thesis section 4.2).
"""

from __future__ import annotations

from functools import cached_property
from itertools import combinations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linprog

from geoauv.core import allocation as kernels
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]
AXES = ("surge", "sway", "heave", "roll", "pitch", "yaw")
AXIS_UNITS = ("N", "N", "N", "N m", "N m", "N m")


def axis_envelope(vehicle: Vehicle) -> Array:
    """Largest pure generalized force along each body axis inside the thrust limits.

    Row k holds (min, max) of sigma_k over lb <= u <= ub with T u = sigma_k e_k (a linear
    program per axis and sign); (0, 0) for an axis the thrusters cannot push alone.
    """
    tm = vehicle.thruster_matrix
    low, high = vehicle.thrust_limits
    bounds = list(zip(low, high, strict=True))
    out = np.zeros((6, 2))
    for k in range(6):
        others = [i for i in range(6) if i != k]
        for col, sign in ((0, -1.0), (1, 1.0)):
            res = linprog(-sign * tm[k], A_eq=tm[others], b_eq=np.zeros(5), bounds=bounds,
                          method="highs")
            out[k, col] = tm[k] @ res.x if res.status == 0 else 0.0
    return np.where(np.abs(out) < 1e-12, 0.0, out)


def thrust_facets(matrix: ArrayLike, low: ArrayLike, high: ArrayLike) -> tuple[Array, Array]:
    """The generalized forces the thrusters can make, as inequalities: {T u : low <= u <= high}.

    That set is a zonotope in the range of T (generators: the columns t_k). With Q an
    orthonormal basis of range(T) (d columns), each facet is spanned by d - 1 generators; its
    normal n (in range coordinates) has the support h(n) = sum_k max(n.t_k low_k, n.t_k high_k).
    Returns (H, h) with rows H = n^T Q^T (in body coordinates, N and N m): a sigma in range(T)
    can be made within the limits iff H sigma <= h. Exact, no sampling; the null-space freedom
    of the allocation is what the projection onto range(T) eliminates.
    """
    tm = np.asarray(matrix, dtype=float)
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    u, s, _ = np.linalg.svd(tm)
    rank = int(np.sum(s > 1e-10 * s.max()))
    basis = u[:, :rank]
    gens = basis.T @ tm  # rank x n
    normals = []
    for subset in combinations(range(tm.shape[1]), rank - 1):
        left, sv, _ = np.linalg.svd(gens[:, subset])
        if rank > 1 and sv.min() <= 1e-10 * s.max():
            continue  # the generators span less than a facet
        normals += [left[:, -1], -left[:, -1]]
    _, first = np.unique(np.round(np.array(normals), 9), axis=0, return_index=True)
    normal = np.array(normals)[np.sort(first)]  # facets x rank
    proj = normal @ gens  # facets x n
    support = np.sum(np.maximum(proj * low, proj * high), axis=1)
    return normal @ basis.T, support


class Allocator:
    """Thruster allocation for one vehicle: sigma (6, N and N m) -> u (n, N).

    ``pseudo_inverse`` is the thesis's u = T^+ sigma (section 4.2). ``bounded`` keeps the same
    generalized force but moves along the null space of T (the LAUV's six thrusters span five
    directions: a one-dimensional null space) to the allocation closest to T^+ sigma that
    stays inside the thrust limits, when there is one.
    """

    def __init__(self, vehicle: Vehicle) -> None:
        self.matrix = vehicle.thruster_matrix
        # Rounded to 15 decimals: SVD leaves ~1e-17 differences between entries that are equal
        # in exact arithmetic, which break the port/starboard and fore/aft symmetry of a
        # symmetric vehicle. The LAUV is open-loop unstable in roll while it heaves (see
        # docs/missions.md), so such a seed would grow to 1e-4 over mission 2.
        self.pinv = np.round(np.linalg.pinv(self.matrix), 15)
        _, s, vt = np.linalg.svd(self.matrix)
        rank = int(np.sum(s > 1e-10 * s.max()))
        self.null = vt[rank:].T  # n x k, orthonormal
        self.low, self.high = vehicle.thrust_limits
        self.names = [t.name for t in vehicle.thrusters]
        self.facets, self.support = thrust_facets(self.matrix, self.low, self.high)

    def load(self, sigma: ArrayLike) -> Array:
        """Share of the limits sigma needs with the best allocation (1 = at a limit; rows of
        sigma give one share each): max_f H_f sigma / h_f over the facets of
        :func:`thrust_facets`. sigma is within the limits shrunk by a margin F (every thruster
        keeping a share F of its limit free) iff load <= 1 - F; assumes low < 0 < high."""
        ratio = np.asarray(sigma, dtype=float) @ self.facets.T / self.support
        return ratio.max(axis=-1)

    def pseudo_inverse(self, sigma: ArrayLike) -> Array:
        """u = T^+ sigma (least squares; the residual T u - sigma is what T cannot make)."""
        return self.pinv @ np.asarray(sigma, dtype=float)

    def residual(self, sigma: ArrayLike) -> Array:
        """T T^+ sigma - sigma: the part of sigma outside the range of T."""
        sigma = np.asarray(sigma, dtype=float)
        return self.matrix @ (self.pinv @ sigma) - sigma

    def bounded(self, sigma: ArrayLike) -> tuple[Array, bool]:
        """(u, within_limits): T u = T T^+ sigma with u in the limits if possible.

        Among the allocations u = T^+ sigma + N z the one nearest T^+ sigma inside the limits
        (exact for a one-dimensional null space, a small QP otherwise); when none exists, the
        one with the smallest worst violation, and False.
        """
        u0 = self.pseudo_inverse(sigma)
        if np.all(u0 >= self.low - 1e-12) and np.all(u0 <= self.high + 1e-12):
            return u0, True
        if self.null.shape[1] == 0:
            return u0, False
        if self.null.shape[1] == 1:
            return self._bounded_line(u0)
        if self.null.shape[1] == kernels.MAX_NULL:
            return self._bounded_plane(u0)
        return self._bounded_qp(u0)

    def _bounded_plane(self, u0: Array) -> tuple[Array, bool]:
        """A null plane (eight thrusters of rank 6): the exact least move of the compiled
        core (:func:`geoauv.core.allocation.allocate_plane`), tested against scipy's QP."""
        u = np.array(u0, dtype=float)
        if kernels.allocate_plane(self._kernel, u):
            return u, True
        return self._least_violation(u0), False

    @cached_property
    def _kernel(self) -> kernels.Allocation:
        return kernels.allocation(self.pinv, self.null, self.low, self.high)

    def _bounded_line(self, u0: Array) -> tuple[Array, bool]:
        n = self.null[:, 0]
        fixed = np.abs(n) <= 1e-12  # thrusters the null space does not move
        out_of_range = (u0 > self.high + 1e-12) | (u0 < self.low - 1e-12)
        if np.any(out_of_range & fixed):
            return self._least_violation(u0), False
        lo, hi = -np.inf, np.inf
        for k in np.flatnonzero(~fixed):
            a, b = (self.low[k] - u0[k]) / n[k], (self.high[k] - u0[k]) / n[k]
            lo, hi = max(lo, min(a, b)), min(hi, max(a, b))
        if lo <= hi:
            return u0 + float(np.clip(0.0, lo, hi)) * n, True
        return self._least_violation(u0), False

    def _bounded_qp(self, u0: Array) -> tuple[Array, bool]:
        from scipy.optimize import minimize

        cons = [{"type": "ineq", "fun": lambda z: self.high - (u0 + self.null @ z)},
                {"type": "ineq", "fun": lambda z: (u0 + self.null @ z) - self.low}]
        res = minimize(lambda z: z @ z, np.zeros(self.null.shape[1]), jac=lambda z: 2 * z,
                       constraints=cons, method="SLSQP")
        u = u0 + self.null @ res.x
        if res.success and np.all(u >= self.low - 1e-9) and np.all(u <= self.high + 1e-9):
            return u, True
        return self._least_violation(u0), False

    def _least_violation(self, u0: Array) -> Array:
        """The null-space move that minimises the largest thrust relative to its limit."""
        k = self.null.shape[1]
        scale = np.maximum(self.high, -self.low)
        # minimise t subject to -t*scale <= u0 + N z <= t*scale (variables z, t)
        a_ub = np.block([[self.null, -scale[:, None]], [-self.null, -scale[:, None]]])
        b_ub = np.concatenate((-u0, u0))
        res = linprog(np.r_[np.zeros(k), 1.0], A_ub=a_ub, b_ub=b_ub,
                      bounds=[(None, None)] * k + [(0, None)], method="highs")
        return u0 + self.null @ res.x[:k] if res.status == 0 else u0


def thrust_to_power(curve_power: ArrayLike, curve_thrust: ArrayLike, thrust: ArrayLike) -> Array:
    """NXT motor power (-100..100) for a thrust (N), inverting a thrust curve.

    The curve may have a dead band (zero thrust over a range of powers): a positive thrust
    maps onto the branch above it, a negative one below it, zero thrust to power 0
    (:func:`geoauv.core.allocation.thrust_power`).
    """
    power, force = (np.ascontiguousarray(c, dtype=float) for c in (curve_power, curve_thrust))
    thrust = np.asarray(thrust, dtype=float)
    return np.array([kernels.thrust_power(power, force, float(x)) for x in thrust.ravel()]
                    ).reshape(thrust.shape)


def whole_power(curve_power: ArrayLike, curve_thrust: ArrayLike,
                wanted: float) -> tuple[int, float]:
    """The whole NXT power (-100..100) nearest a thrust (N) through the curve, and the thrust
    (N) that power gives on the curve (zero inside the dead band;
    :func:`geoauv.core.allocation.whole_power`)."""
    power, thrust = kernels.whole_power(np.ascontiguousarray(curve_power, dtype=float),
                                        np.ascontiguousarray(curve_thrust, dtype=float),
                                        float(wanted))
    return int(power), float(thrust)


def dithered_powers(curve_power: ArrayLike, curve_thrust: ArrayLike, thrust: ArrayLike) -> Array:
    """Whole NXT powers whose thrust, carried error and all, averages to the wanted thrust.

    The brick takes integer powers; on a quadratic thrust curve one step near full power is
    2-3 % of the thrust, and plain rounding leaves steady errors (a pitch moment from the four
    vertical thrusters, which then tilts the whole 2.7 N they push). Error diffusion: each
    sample's thrust error is added to the next sample's target.
    """
    thrust = np.asarray(thrust, dtype=float)
    out = np.zeros(thrust.size, dtype=int)
    carried = 0.0
    for k, target in enumerate(thrust):
        out[k], delivered = whole_power(curve_power, curve_thrust, target + carried)
        carried = target + carried - delivered
    return out
