"""Is a plan flyable? Realizability against gravity and buoyancy (eq. 3.5) and thrust limits.

Each motion is sampled densely; at every sample the generalized force sigma(t) of
:mod:`geoauv.motion` must lie in the range of the thruster matrix (else the motion is not
realizable: gravity and buoyancy push where no thruster can) and the bounded allocation must
stay within the thrust limits (else the thrusters saturate).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from geoauv.allocation import AXES, Allocator
from geoauv.motion import KinematicMotion, MotionForce, Plan
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]
SAMPLES = 401
REALIZABLE_TOL = 1e-9  # N (and N m) of sigma outside the range of T


@dataclass(frozen=True)
class Saturation:
    """Thruster ``index`` (0-based) beyond its limit from t0 to t1 (s), by up to ``excess`` N."""

    index: int
    name: str
    t0: float
    t1: float
    excess: float
    peak: float
    limit: float


@dataclass(frozen=True)
class MotionReport:
    """Sampled checks of one motion; times are mission times (s)."""

    index: int
    name: str
    t: Array
    sigma: Array
    thrust: Array
    outside: Array
    unrealizable: list[tuple[float, float]] = field(default_factory=list)
    direction: str = ""
    saturations: list[Saturation] = field(default_factory=list)

    @property
    def realizable(self) -> bool:
        return not self.unrealizable

    @property
    def saturated(self) -> bool:
        return bool(self.saturations)

    @property
    def peak_thrust(self) -> Array:
        return np.abs(self.thrust).max(axis=0)


def _intervals(t: Array, mask: Array) -> list[tuple[float, float]]:
    """Maximal runs of True in mask, as (first, last) sample times."""
    out, start = [], None
    for k, flag in enumerate(mask):
        if flag and start is None:
            start = k
        if start is not None and (not flag or k == len(mask) - 1):
            end = k if flag else k - 1
            out.append((float(t[start]), float(t[end])))
            start = None
    return out


def direction_name(vector: Array) -> str:
    """'sway' or '0.71 surge + 0.71 yaw': the body axes a generalized force points along."""
    v = np.asarray(vector, dtype=float)
    v = v / np.abs(v).max()
    parts = [(abs(c), AXES[k], c) for k, c in enumerate(v) if abs(c) > 0.05]
    parts.sort(reverse=True)
    if len(parts) == 1:
        return parts[0][1]
    return " + ".join(f"{c:.2g} {name}" for _, name, c in parts)


def check_motion(vehicle: Vehicle, allocator: Allocator, motion: KinematicMotion, index: int,
                 t_start: float, samples: int = SAMPLES) -> MotionReport:
    """Sample a motion: sigma, allocated thrust, what lies outside range(T), saturation."""
    local = np.linspace(0.0, motion.duration, samples)
    force = MotionForce(vehicle, motion)
    sigma = np.array([force(t) for t in local])
    outside = np.array([allocator.residual(s) for s in sigma])
    thrust = np.array([allocator.bounded(s)[0] for s in sigma])
    t = t_start + local
    size = np.linalg.norm(outside, axis=1)
    bad = size > REALIZABLE_TOL * (1.0 + np.linalg.norm(sigma, axis=1))
    worst = outside[int(np.argmax(size))]
    return MotionReport(
        index=index, name=motion.name, t=t, sigma=sigma, thrust=thrust, outside=outside,
        unrealizable=_intervals(t, bad),
        direction=direction_name(worst) if bad.any() else "",
        saturations=_saturations(allocator, t, thrust),
    )


def _saturations(allocator: Allocator, t: Array, thrust: Array) -> list[Saturation]:
    out = []
    for k, name in enumerate(allocator.names):
        over = np.maximum(thrust[:, k] - allocator.high[k], allocator.low[k] - thrust[:, k])
        for t0, t1 in _intervals(t, over > 1e-9):
            run = (t >= t0) & (t <= t1)
            peak_at = int(np.argmax(np.where(run, over, -np.inf)))
            limit = allocator.high[k] if thrust[peak_at, k] > 0 else allocator.low[k]
            out.append(Saturation(k, name, t0, t1, float(over[peak_at]),
                                  float(thrust[peak_at, k]), float(limit)))
    return out


def check_plan(vehicle: Vehicle, plan: Plan, samples: int = SAMPLES) -> list[MotionReport]:
    """:func:`check_motion` for every motion of a plan."""
    allocator = Allocator(vehicle)
    return [check_motion(vehicle, allocator, m, k, t0, samples)
            for k, (m, t0) in enumerate(zip(plan.motions, plan.start_times, strict=True))]


def fits(vehicle: Vehicle, allocator: Allocator, motion: KinematicMotion,
         samples: int = SAMPLES) -> bool:
    """Does the bounded allocation stay within every limit along the whole motion?"""
    local = np.linspace(0.0, motion.duration, samples)
    force = MotionForce(vehicle, motion)
    return all(allocator.bounded(force(t))[1] for t in local)


def shortest_duration(vehicle: Vehicle, motion: KinematicMotion, margin: float = 0.0,
                      samples: int = SAMPLES, allocator: Allocator | None = None
                      ) -> float | None:
    """The shortest duration (s) of the motion's profile inside the thrust limits, exactly.

    With u = t/T, sigma(u) = A(u) w - P(u), w = 1/T^2 (:meth:`MotionForce.scaled`). Keeping
    a share ``margin`` of every limit free, the allocations T^+ sigma + N z inside the limits
    exist iff H sigma <= (1 - margin) h (:func:`geoauv.allocation.thrust_facets`: the
    null-space freedom z eliminated exactly). The linear program max w subject to
    H (A(u_j) w - P(u_j)) <= (1 - margin) h at every sample u_j has one variable, so its
    optimum is the least ratio over the rows that bind: w* = min (h' + H P) / (H A) over
    H A > 0; T = 1/sqrt(w*). No bisection and no tolerance; None when some sample cannot be
    held at any speed (a row with H A <= 0 and H P < -h'), or the profile never moves.
    """
    allocator = allocator or Allocator(vehicle)
    u = np.linspace(0.0, 1.0, samples)
    p, dp, ddp = motion.profile(u)
    force = MotionForce(vehicle, motion)
    pull = force.scaled(dp, ddp) @ allocator.facets.T  # H A, samples x facets
    room = (1.0 - margin) * allocator.support + force.restoring(p) @ allocator.facets.T
    if vehicle.has_linear_drag:
        return _shortest_with_linear(pull, force.scaled_linear(dp) @ allocator.facets.T, room)
    scale = np.abs(pull).max()
    binding = pull > 1e-12 * scale
    if np.any(room[~binding] < -1e-12) or not binding.any():
        return None
    w = float(np.min(room[binding] / pull[binding]))
    return 1.0 / np.sqrt(w) if w > 0 else None


def _shortest_with_linear(pull: Array, lin: Array, room: Array) -> float | None:
    """The shortest T when sigma = A y^2 + B y - P with y = 1/T (a linear damping): every row
    a y^2 + b y <= r must hold for all y in [0, y*], so y* is the least positive root of
    a y^2 + b y - r over the rows (r >= 0 at rest, else None); T = 1/y*, exactly."""
    a, b, r = pull.ravel(), lin.ravel(), room.ravel()
    scale = max(np.abs(a).max(), np.abs(b).max())
    rising = (b > 0) | ((b == 0) & (a > 0))  # the row's load grows as the motion speeds up
    if np.any(r < -1e-12 * max(scale, 1.0)) or np.any((r <= 0) & rising):
        return None
    roots = np.full(a.shape, np.inf)
    quad = np.abs(a) > 1e-12 * scale
    disc = b * b + 4.0 * a * np.maximum(r, 0.0)
    real = quad & (disc >= 0)
    sq = np.sqrt(np.where(real, disc, 0.0))
    for sign in (1.0, -1.0):
        with np.errstate(divide="ignore", invalid="ignore"):
            root = np.where(real, (-b + sign * sq) / (2.0 * np.where(quad, a, 1.0)), np.inf)
        roots = np.where((root > 0) & (root < roots), root, roots)
    flat = ~quad & (b > 1e-12 * scale)
    roots[flat] = np.minimum(roots[flat], np.maximum(r[flat], 0.0) / b[flat])
    y = float(roots.min())
    return 1.0 / y if 0 < y < np.inf else None


def margin_left(vehicle: Vehicle, plan: Plan, samples: int = SAMPLES) -> list[float]:
    """Per motion, the share of the limits left free at the motion's tightest moment with the
    best allocation: 1 - max_t load(sigma(t)) (:meth:`Allocator.load`); negative = beyond."""
    allocator = Allocator(vehicle)
    out = []
    for motion in plan.motions:
        sigma = MotionForce(vehicle, motion).at_times(np.linspace(0, motion.duration, samples))
        out.append(float(1.0 - allocator.load(sigma).max()))
    return out


def bang_bang_time(mass: float, drag: float, force: float, length: float) -> float:
    """Least rest-to-rest time (s) of m x'' + D x'|x'| = F(t), |F| <= ``force``, over
    ``length`` (m, or rad with m and D rotational): full force, then full reverse force.

    Accelerating v^2 = F/D (1 - e^{-a x}), braking v^2 = F/D (e^{a (L - x)} - 1), a = 2D/m;
    they meet at x1 = L + (log1p(e^{-aL}) - ln 2) / a with v1 = sqrt(F/D) z,
    z = sqrt(1 - e^{-a x1}); the two arcs take k atanh(z) and k atan(z), k = m / sqrt(F D),
    and atanh(z) = ln(1 + z) + a x1 / 2 exactly (no overflow for the stiff rotations).
    """
    length = abs(length)
    if drag <= 1e-9 * mass:
        return 2.0 * float(np.sqrt(length * mass / force))
    a = 2.0 * drag / mass
    x1 = length + (np.log1p(np.exp(-a * length)) - np.log(2.0)) / a
    z = np.sqrt(-np.expm1(-a * x1))
    k = mass / np.sqrt(force * drag)
    return float(k * (np.log1p(z) + 0.5 * a * x1 + np.arctan(z)))


def duration_floor(vehicle: Vehicle, motion: KinematicMotion, margin: float = 0.0,
                   allocator: Allocator | None = None) -> float:
    """A lower bound (s) on the duration of any rest-to-rest profile of a pure motion (one
    body axis k) inside the limits less the margin; 0 for other motions or metrics.

    With a diagonal metric, a motion along one axis has no Coriolis force (ad*_xi G xi = 0),
    so its k-th force component is m_k x'' + D_k x'|x'| - P_k with x = s L; the thrusters
    make at most F_k = (1 - margin) max over the thrust box of |(T u)_k|, and P_k is at most
    its largest value on 101 samples of the motion (1 % added for between the samples):
    :func:`bang_bang_time` with F_k + max|P_k| bounds every profile from below.
    """
    metric, twist = vehicle.metric, motion.twist
    axes = np.flatnonzero(twist)
    if len(axes) != 1 or np.any(np.abs(metric - np.diag(np.diag(metric))) > 0):
        return 0.0
    k = int(axes[0])
    allocator = allocator or Allocator(vehicle)
    row = allocator.matrix[k]
    push = (1.0 - margin) * float(np.sum(np.maximum(np.abs(row * allocator.low),
                                                    np.abs(row * allocator.high))))
    pull = float(np.abs(MotionForce(vehicle, motion).restoring(
        np.linspace(0.0, 1.0, 101))[:, k]).max())
    force = push + 1.01 * pull
    if force <= 0:
        return 0.0
    return bang_bang_time(float(metric[k, k]), float(vehicle.drag[k]), force, float(twist[k]))
