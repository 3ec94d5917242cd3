"""Kinematic motions and their controls (thesis section 3.1, eqs. 3.4-3.6).

A kinematic motion is the integral curve of a decoupling field, gamma(s) = gamma0 exp(s xi),
flown rest to rest: s = p(t / T) on [0, T] with a profile p(0) = 0, p(1) = 1,
p'(0) = p'(1) = 0. Here xi is the whole displacement (a twist in body axes: metres and
radians), so s runs from 0 to 1. Along it the body velocity is s_dot xi and the generalized
force that produces the motion is

    sigma(t) = G (s_ddot xi + s_dot^2 nabla_xi xi) + D |s_dot xi| s_dot xi - P(gamma(t)),

the kinematic control of eq. (3.4) (written as a force) plus the compensation of gravity and
buoyancy of eq. (3.5). It is realizable only while sigma(t) is in the range of T. The drag
term is D |xi| xi s_dot |s_dot|, not s_dot^2: a profile that runs backwards for a while
(s_dot < 0) is braked by the drag, not pushed.

With u = t / T: s_dot = p'(u) / T and s_ddot = p''(u) / T^2, so
sigma = A(u) / T^2 - P(R(p(u))) with A(u) = p'' G xi + p'^2 G nabla_xi xi + p'|p'| D|xi| xi
(:meth:`MotionForce.scaled`), the form the exact time scaling of :mod:`geoauv.feasibility`
and the time-optimal profiles of :mod:`geoauv.topp` use.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import sympy as sp
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import PPoly

from geoauv import se3
from geoauv.connection import covariant_derivative, drag_correction
from geoauv.core import forcing as core_forcing
from geoauv.core import reference_only
from geoauv.core.pieces import profile_pieces
from geoauv.dynamics import restoring_matrix
from geoauv.errors import InputError
from geoauv.formula import parse_formula
from geoauv.intervals import finite_on
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]
_U = sp.Symbol("u")
_CHECK_POINTS = 101  # samples of u in [0, 1] on which a profile must be real and finite


@dataclass(frozen=True)
class Profile:
    """A rest-to-rest reparameterization s = p(u), u = t/T in [0, 1] (C^2, given in sympy)."""

    name: str
    expression: str

    def __post_init__(self) -> None:
        expr = parse_formula(self.expression, {"u": _U})  # whitelist parser, never eval
        symbolic = [sp.diff(expr, _U, k) for k in range(3)]
        for k, name in enumerate(("p(u)", "p'(u)", "p''(u)")):  # the whole of [0, 1], proved
            at = finite_on(symbolic[k], _U, 0.0, 1.0)
            if at is not None:
                raise InputError(f"reparameterization '{self.expression}': expected {name} "
                                 f"real and finite for u in [0, 1] (not shown so near u = "
                                 f"{at:.6g}: a pole, a root or logarithm of a negative "
                                 "number, or an overflow)")
        derivs = [sp.lambdify(_U, d, "numpy") for d in symbolic]
        object.__setattr__(self, "_funcs", derivs)
        grid = np.linspace(0.0, 1.0, _CHECK_POINTS)
        for k, name in enumerate(("p(u)", "p'(u)", "p''(u)")):
            with np.errstate(all="ignore"):
                values = np.asarray(derivs[k](grid))
            if np.iscomplexobj(values) or not np.all(np.isfinite(values)):
                raise InputError(f"reparameterization '{self.expression}': expected {name} "
                                 f"real and finite for u in [0, 1]")
        checks = {"p(0) = 0": (0, 0.0, 0.0), "p(1) = 1": (0, 1.0, 1.0),
                  "p'(0) = 0": (1, 0.0, 0.0), "p'(1) = 0": (1, 1.0, 0.0)}
        for what, (k, u, want) in checks.items():
            got = float(derivs[k](u))
            if abs(got - want) > 1e-9:
                raise InputError(f"reparameterization '{self.expression}': expected {what} "
                                 f"(rest to rest), got {got:.6g}")

    def __call__(self, u: ArrayLike) -> tuple[Array, Array, Array]:
        """p(u), p'(u), p''(u) (derivatives with respect to u)."""
        u = np.asarray(u, dtype=float)
        return tuple(np.broadcast_to(np.asarray(f(u), dtype=float), u.shape).copy()
                     for f in self._funcs)  # type: ignore[attr-defined]


CUBIC = Profile("cubic", "3*u**2 - 2*u**3")  # the thesis's tau, normalised
QUINTIC = Profile("quintic", "10*u**3 - 15*u**4 + 6*u**5")  # also p'' = 0 at both ends
PROFILES = {"cubic": CUBIC, "quintic": QUINTIC}


class PiecewiseProfile:
    """A rest-to-rest profile s = p(u) given as a piecewise polynomial in u = t/T.

    ``breaks`` (m + 1 values from 0 to 1, increasing) and ``coefficients`` (m rows, one per
    interval, highest power first: row i gives p(u) = sum_j c_ij (u - u_i)^(k-j)); this is
    scipy's PPoly with ``c = coefficients.T``, which :attr:`ppoly` returns. The time-optimal
    profiles of :mod:`geoauv.topp` are piecewise quadratic (constant path acceleration per
    interval). Checked: p(0) = 0, p(1) = 1, p'(0) = p'(1) = 0, p and p' continuous.
    """

    name = "time-optimal"

    def __init__(self, breaks: ArrayLike, coefficients: ArrayLike) -> None:
        self.breaks = np.asarray(breaks, dtype=float)
        self.coefficients = np.atleast_2d(np.asarray(coefficients, dtype=float))
        b, c = self.breaks, self.coefficients
        if b.ndim != 1 or len(b) < 2 or b[0] != 0.0 or b[-1] != 1.0 or np.any(np.diff(b) <= 0):
            raise InputError("piecewise profile: expected breaks increasing from 0 to 1, got "
                             f"{len(b)} value(s) from {b.min():g} to {b.max():g}")
        if c.shape[0] != len(b) - 1 or not np.all(np.isfinite(c)):
            raise InputError(f"piecewise profile: expected {len(b) - 1} rows of finite "
                             f"coefficients (one per interval), got {c.shape[0]}")
        self.ppoly = PPoly(c.T, b)
        self._derivs = [self.ppoly, self.ppoly.derivative(1), self.ppoly.derivative(2)]
        self._check()

    def _check(self) -> None:
        p, dp = self._derivs[0], self._derivs[1]
        inner = self.breaks[1:-1]
        ends = {"p(0) = 0": (p(0.0), 0.0), "p(1) = 1": (p(1.0), 1.0),
                "p'(0) = 0": (dp(0.0), 0.0), "p'(1) = 0": (dp(1.0), 0.0)}
        for what, (got, want) in ends.items():
            if abs(float(got) - want) > 1e-9:
                raise InputError(f"piecewise profile: expected {what} (rest to rest), got "
                                 f"{float(got):.6g}")
        for what, f in (("p", p), ("p'", dp)):
            jump = np.abs(f(inner) - _left_limit(f, self.breaks))
            if np.max(jump, initial=0.0) > 1e-7:
                raise InputError(f"piecewise profile: {what} jumps by {np.max(jump):.3g} at a "
                                 "break (expected continuous)")

    def __call__(self, u: ArrayLike) -> tuple[Array, Array, Array]:
        """p(u), p'(u), p''(u) (derivatives with respect to u)."""
        u = np.asarray(u, dtype=float)
        return tuple(np.asarray(f(u), dtype=float) for f in self._derivs)  # type: ignore


def _left_limit(f: PPoly, breaks: Array) -> Array:
    """Values at the inner breaks of the polynomial of the interval that ends there."""
    steps = np.diff(breaks)[:-1]
    order = f.c.shape[0]
    powers = steps[None, :] ** np.arange(order - 1, -1, -1)[:, None]
    return np.sum(f.c[:, :-1] * powers, axis=0)


def profile(spec: str) -> Profile:
    """'cubic', 'quintic', or a formula in u such as '(1 - cos(pi*u))/2'."""
    return PROFILES.get(spec) or Profile("custom", spec)


@dataclass(frozen=True)
class KinematicMotion:
    """gamma(t) = start exp(p(t/T) xi) on [0, T], from rest to rest."""

    name: str
    twist: Array
    start: Array
    duration: float
    profile: Profile | PiecewiseProfile = CUBIC

    def progress(self, t: ArrayLike) -> tuple[Array, Array, Array]:
        """s(t), s_dot(t), s_ddot(t) for t in [0, T] (clipped outside)."""
        u = np.clip(np.asarray(t, dtype=float) / self.duration, 0.0, 1.0)
        p, dp, ddp = self.profile(u)
        return p, dp / self.duration, ddp / self.duration**2

    def pose(self, t: float) -> Array:
        """4x4 pose at time t (s): start exp(s(t) xi)."""
        s, _, _ = self.progress(t)
        return self.start @ se3.exp(float(s) * self.twist)

    def poses(self, t: ArrayLike) -> Array:
        """4x4 poses (N, 4, 4) at the times t (N,) (s): value for value :meth:`pose`, with
        the profile evaluated once for all of them."""
        s, _, _ = self.progress(np.atleast_1d(np.asarray(t, dtype=float)))
        return np.array([self.start @ se3.exp(float(s_k) * self.twist) for s_k in s]
                        ).reshape(s.size, 4, 4)

    @property
    def end(self) -> Array:
        return self.start @ se3.exp(self.twist)

    def body_velocity(self, t: ArrayLike) -> Array:
        """Body twist s_dot(t) xi, shape (..., 6)."""
        _, ds, _ = self.progress(t)
        return np.multiply.outer(ds, self.twist)

    def force(self, vehicle: Vehicle, t: float) -> Array:
        """sigma(t) = G (s_ddot xi + s_dot^2 nabla_xi xi) + D|s_dot xi| s_dot xi + L s_dot xi
        - P(R(t))."""
        return MotionForce(vehicle, self)(t)

    def with_duration(self, duration: float) -> KinematicMotion:
        return KinematicMotion(self.name, self.twist, self.start, duration, self.profile)

    def with_profile(self, prof: Profile | PiecewiseProfile) -> KinematicMotion:
        return KinematicMotion(self.name, self.twist, self.start, self.duration, prof)


class MotionForce:
    """sigma(t) of one motion for one vehicle, with the constant parts computed once.

    G xi, G nabla_xi xi, D |xi| xi and L xi (the linear damping's part, zero for the LAUV)
    do not depend on t; what does is the progress s(t) and,
    through the attitude R(t) = R0 exp(s(t) xi)_R, the restoring force P (eqs. 3.4 and 3.5).
    P is linear in the body down axis k = R^T e3, P = M k, so it is evaluated for many
    progress values at once (:meth:`at_times`, the Python definition). A call is evaluated by
    the compiled core (:func:`geoauv.core.forcing.motion_force`) when the profile has a
    piecewise-polynomial form, tested against :meth:`reference`.
    """

    def __init__(self, vehicle: Vehicle, motion: KinematicMotion) -> None:
        self.vehicle, self.motion = vehicle, motion
        metric, xi = vehicle.metric, motion.twist
        self.g_xi = metric @ xi
        self.g_nabla = metric @ covariant_derivative(metric, xi, xi)
        # D |xi| xi, from the connection's |v| v drag term (eq. 2.7)
        self.drag = metric @ drag_correction(metric, vehicle.drag, xi)
        self.linear = vehicle.linear_drag * xi  # L xi
        self._down_matrix = restoring_matrix(vehicle)
        angle = float(np.linalg.norm(xi[3:]))
        self._angle = angle
        self._axis = se3.hat3(xi[3:] / angle) if angle > 0 else np.zeros((3, 3))
        self._down0 = motion.start[2, :3]

    @cached_property
    def pieces(self) -> tuple[Array, Array] | None:
        """The profile's pieces for the compiled core (None: the Python reference), made on
        first use (the time scaling needs only the constant parts and P)."""
        return None if reference_only() else profile_pieces(self.motion.profile)

    @cached_property
    def kernel(self) -> core_forcing.Motion | None:
        """The motion as the compiled core reads it (:class:`geoauv.core.forcing.Motion`;
        None: the Python reference)."""
        if self.pieces is None:
            return None
        vehicle, motion = self.vehicle, self.motion
        arm = (vehicle.weight * np.asarray(vehicle.center_of_gravity)
               - vehicle.buoyancy * np.asarray(vehicle.center_of_buoyancy))
        constants = (self.g_xi, self.g_nabla, self.drag, self.linear,
                     vehicle.weight - vehicle.buoyancy, arm)
        return core_forcing.motion(motion.duration, motion.twist, motion.start, constants,
                                   self.pieces)

    def __call__(self, t: float) -> Array:
        if self.pieces is None:
            return self.reference(t)
        out = np.empty(6)
        core_forcing.motion_force(float(t), self.kernel, out)
        return out

    def at(self, times: ArrayLike) -> tuple[Array, Array]:
        """sigma (rows) and the 4x4 planned pose at each local time (s)."""
        times = np.ascontiguousarray(times, dtype=float)
        if self.pieces is None:
            return (self.at_times(times).reshape(times.size, 6),
                    np.array([self.motion.pose(t) for t in times]).reshape(times.size, 4, 4))
        out, poses = np.empty((times.size, 6)), np.empty((times.size, 4, 4))
        core_forcing.motion_samples(times, self.kernel, out, poses)
        return out, poses

    def reference(self, t: float) -> Array:
        """sigma(t) in Python (numpy and the formula's profile)."""
        return self.at_times(np.array([t], dtype=float))[0]

    def scaled(self, dp: ArrayLike, ddp: ArrayLike) -> Array:
        """A = p'' G xi + p'^2 G nabla_xi xi + p'|p'| D|xi| xi (rows per sample): sigma is
        A / T^2 + p' L xi / T - P for a profile with these derivatives in u = t / T (the
        linear part: :meth:`scaled_linear`)."""
        dp, ddp = np.asarray(dp, dtype=float), np.asarray(ddp, dtype=float)
        return (np.multiply.outer(ddp, self.g_xi) + np.multiply.outer(dp * dp, self.g_nabla)
                + np.multiply.outer(dp * np.abs(dp), self.drag))

    def scaled_linear(self, dp: ArrayLike) -> Array:
        """p' L xi (rows per sample): the linear damping's part of sigma times T."""
        return np.multiply.outer(np.asarray(dp, dtype=float), self.linear)

    def restoring(self, s: ArrayLike) -> Array:
        """P(R0 exp(s xi)_R) for each progress s (rows), N and N m."""
        s = np.asarray(s, dtype=float)
        a, b = np.sin(s * self._angle), 1.0 - np.cos(s * self._angle)
        k0 = self._down0
        down = (k0 + np.multiply.outer(a, k0 @ self._axis)
                + np.multiply.outer(b, k0 @ self._axis @ self._axis))
        return down @ self._down_matrix.T

    def at_times(self, t: ArrayLike) -> Array:
        """sigma at local times t (rows), vectorized, in Python."""
        s, ds, dds = self.motion.progress(t)
        return (np.multiply.outer(dds, self.g_xi) + np.multiply.outer(ds * ds, self.g_nabla)
                + np.multiply.outer(ds * np.abs(ds), self.drag)
                + np.multiply.outer(ds, self.linear) - self.restoring(s))


@dataclass(frozen=True)
class Plan:
    """Kinematic motions flown one after another, at rest in between (section 3.1)."""

    motions: tuple[KinematicMotion, ...]

    @property
    def start_times(self) -> Array:
        return np.concatenate(([0.0], np.cumsum([m.duration for m in self.motions])[:-1]))

    @property
    def duration(self) -> float:
        return float(sum(m.duration for m in self.motions))

    def locate(self, t: ArrayLike) -> tuple:
        """Index of the motion flown at time t (s) and the time since it began; for an array
        of times (N,), the arrays of both."""
        starts = self.start_times
        k = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(starts) - 1)
        if np.ndim(t) == 0:
            return int(k), min(t - starts[k], self.motions[int(k)].duration)
        durations = np.array([m.duration for m in self.motions])
        return k, np.minimum(np.asarray(t, dtype=float) - starts[k], durations[k])

    def states(self, t: Array) -> tuple[Array, Array]:
        """The 4x4 poses (N, 4, 4) and body twists (N, 6) at the mission times t (N,), motion
        by motion: value for value what :meth:`pose` and :meth:`body_velocity` give."""
        index, local = self.locate(t)
        poses, twists = np.empty((local.size, 4, 4)), np.empty((local.size, 6))
        for k, motion in enumerate(self.motions):
            rows = np.flatnonzero(index == k)
            poses[rows], twists[rows] = motion.poses(local[rows]), motion.body_velocity(local[rows])
        return poses, twists

    def pose(self, t: float) -> Array:
        k, local = self.locate(t)
        return self.motions[k].pose(local)

    def body_velocity(self, t: float) -> Array:
        k, local = self.locate(t)
        return self.motions[k].body_velocity(local)

    def force(self, vehicle: Vehicle, t: float) -> Array:
        k, local = self.locate(t)
        return self.motions[k].force(vehicle, local)

    def motion_forces(self, vehicle: Vehicle) -> list[MotionForce]:
        """sigma(t) of each motion, in local time (0 at the motion's start)."""
        return [MotionForce(vehicle, m) for m in self.motions]
