"""sigma(t) (N, N m, body axes) for the integrator: held constant, interpolated in a table,
or the thrust of a planned motion -- its force sigma(t) = G (s_ddot xi + s_dot^2 nabla_xi xi)
+ D |s_dot xi| s_dot xi + L s_dot xi - P(R(t)) (eqs. 3.4, 3.5; L the linear damping, zero
for the LAUV), allocated (:mod:`geoauv.core.allocation`)
and delivered by the truth vehicle's thrusters.

The profile s = p(t/T) is a piecewise polynomial (``breaks``, ``coefs``: ascending powers of
u - u_k per piece, :func:`geoauv.core.pieces.profile_pieces`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from numba.extending import overload
from numpy.typing import NDArray

from geoauv.core.allocation import Allocation, allocate
from geoauv.core.arrays import kernel_array
from geoauv.core.lie import exp_coefficients, hat3

Array = NDArray[np.float64]


Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]


class Motion(NamedTuple):
    """A planned motion start exp(s(t) xi) and the constant parts of its force.

    The fixed-size parts are tuples of floats, not arrays: numba passes them by value, with
    no reference counting (an array in a tuple costs two atomic counts each time the tuple is
    passed: on the integrator's hot path, more than the equations)."""

    duration: float  # T (s)
    twist: Vec6  # xi
    start_rot: tuple[Vec3, Vec3, Vec3]  # R0, rows
    start_pos: Vec3  # p0
    g_xi: Vec6  # G xi
    g_quad: Vec6  # G nabla_xi xi
    drag: Vec6  # D |xi| xi
    linear: Vec6  # L xi, the linear damping's part
    weight_minus_buoyancy: float  # W - B (N)
    arm: Vec3  # W r_G - B r_B (N m)
    breaks: Array  # the profile's pieces on [0, 1]
    coefs: Array


class Held(NamedTuple):
    """sigma (N, N m) held constant (the command loop sets it for each piece of a step)."""

    sigma: Array


class Tabled(NamedTuple):
    """sigma interpolated linearly in the rows (t, sigma_1..6) of ``table``, held at its ends."""

    table: Array


class Planned(NamedTuple):
    """The truth's thrust under the allocated force of ``motion`` flown from mission time
    ``t0``: allocated by ``allocation``, delivered through ``truth_matrix`` (6 x n)."""

    motion: Motion
    allocation: Allocation
    truth_matrix: Array
    t0: float


Forcing = Held | Tabled | Planned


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
def progress(t, m):
    """s, s_dot (1/s), s_ddot (1/s^2) of a motion at local time t (clipped to [0, T])."""
    dur = m.duration
    p, dp, ddp = profile_eval(m.breaks, m.coefs, min(max(t / dur, 0.0), 1.0))
    return p, dp / dur, ddp / dur**2


@njit(cache=True)
def motion_force(t, m, out):
    """sigma(t) (N, N m) of a planned motion at local time t (s); writes out, returns s(t).

    The down axis in body axes is k = (R0 exp(s Omega))^T e3; with exp = I + A S + B S^2 and
    S^2 = w w^T - |w|^2 I (w = s Omega) its rows give k = r (1 - B|w|^2) + A r x w
    + B (r . w) w for the third row r of R0.
    """
    p, ds, dds = progress(t, m)
    wx, wy, wz = p * m.twist[3], p * m.twist[4], p * m.twist[5]
    th2 = wx * wx + wy * wy + wz * wz
    a, b, _ = exp_coefficients(np.sqrt(th2))
    rx, ry, rz = m.start_rot[2]
    rw = b * (rx * wx + ry * wy + rz * wz)
    diag = 1.0 - b * th2
    k0 = rx * diag + a * (ry * wz - rz * wy) + rw * wx
    k1 = ry * diag + a * (rz * wx - rx * wz) + rw * wy
    k2 = rz * diag + a * (rx * wy - ry * wx) + rw * wz
    wb, ax, ay, az = m.weight_minus_buoyancy, m.arm[0], m.arm[1], m.arm[2]
    g, q, d = m.g_xi, m.g_quad, m.drag
    ds2, dsa = ds * ds, ds * abs(ds)  # the drag needs s'|s'|: a profile may run backwards
    lin = m.linear
    out[0] = dds * g[0] + ds2 * q[0] + dsa * d[0] + ds * lin[0] - wb * k0
    out[1] = dds * g[1] + ds2 * q[1] + dsa * d[1] + ds * lin[1] - wb * k1
    out[2] = dds * g[2] + ds2 * q[2] + dsa * d[2] + ds * lin[2] - wb * k2
    out[3] = dds * g[3] + ds2 * q[3] + dsa * d[3] + ds * lin[3] - (ay * k2 - az * k1)
    out[4] = dds * g[4] + ds2 * q[4] + dsa * d[4] + ds * lin[4] - (az * k0 - ax * k2)
    out[5] = dds * g[5] + ds2 * q[5] + dsa * d[5] + ds * lin[5] - (ax * k1 - ay * k0)
    return p


@njit(cache=True)
def motion_pose(t, m, out):
    """4x4 pose start exp(s(t) xi) of a motion at local time t (the plan, for outputs)."""
    p, _, _ = progress(t, m)
    twist, rot, pos = np.array(m.twist), np.empty((3, 3)), np.array(m.start_pos)
    for i in range(3):
        for j in range(3):
            rot[i, j] = m.start_rot[i][j]
    v, w = p * twist[:3], p * twist[3:]
    a, b, c = exp_coefficients(np.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2))
    s = hat3(w)
    s2 = s @ s
    eye = np.eye(3)
    out[:3, :3] = rot @ (eye + a * s + b * s2)
    out[:3, 3] = rot @ ((eye + b * s + c * s2) @ v) + pos
    out[3, :3] = 0.0
    out[3, 3] = 1.0


@njit(cache=True)
def motion_samples(times, m, sigmas, poses):
    """sigma (rows) and the 4x4 pose at each local time of one motion (checks, outputs)."""
    for i in range(times.size):
        motion_force(times[i], m, sigmas[i])
        motion_pose(times[i], m, poses[i])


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


@njit(cache=True, inline="always")
def held_force(t, f, out, work):
    """sigma of a :class:`Held` forcing into out; True."""
    sigma = f.sigma  # read once: each read of a tuple's array counts a reference
    for i in range(6):
        out[i] = sigma[i]
    return True


@njit(cache=True, inline="always")
def tabled_force(t, f, out, work):
    """sigma(t) of a :class:`Tabled` forcing into out; True."""
    _interp_table(t, f.table, out)
    return True


@njit(cache=True)
def planned_force(t, f, out, work):
    """sigma(t) of a :class:`Planned` forcing into out (work: scratch of 6 + n); False when
    the planned force could not be allocated within the planning vehicle's limits."""
    n = f.allocation.low.size
    sigma, u = work[:6], work[6:6 + n]
    motion_force(t - f.t0, f.motion, sigma)
    ok = allocate(sigma, f.allocation, u)
    for i in range(6):
        acc = 0.0
        for j in range(n):
            acc += f.truth_matrix[i, j] * u[j]
        out[i] = acc
    return ok


_FORCES = {Held: held_force, Tabled: tabled_force, Planned: planned_force}


def force_at(t, f, out, work):
    """sigma(t) (N, N m) of the forcing f into out (work: scratch of 6 + n); False when a
    planned force could not be allocated within the planning vehicle's limits. Compiled
    callers get the function of f's type, chosen when they are compiled."""
    return _FORCES[type(f)](t, f, out, work)


@overload(force_at, inline="always")
def _force_at_compiled(t, f, out, work):
    force = _FORCES.get(getattr(f, "instance_class", None))
    if force is None:
        return None

    def call(t, f, out, work):
        return force(t, f, out, work)
    return call


# ---- the tuples, from the project's arrays (Python side) ------------------------------------



def motion(duration: float, twist, start, constants, pieces: tuple[Array, Array]) -> Motion:
    """The :class:`Motion` from the start pose (4x4), the force's constant parts
    ``constants`` = (G xi, G nabla_xi xi, D |xi| xi, L xi, W - B, W r_G - B r_B) and the
    profile's ``pieces`` (:func:`geoauv.core.pieces.profile_pieces`)."""
    g_xi, g_quad, drag, linear, weight_minus_buoyancy, arm = constants
    start = np.asarray(start, dtype=float)

    def floats(x):
        return tuple(float(v) for v in np.ravel(x))

    return Motion(float(duration), floats(twist), tuple(floats(row) for row in start[:3, :3]),
                  floats(start[:3, 3]), floats(g_xi), floats(g_quad), floats(drag),
                  floats(linear), float(weight_minus_buoyancy), floats(arm),
                  kernel_array(pieces[0]), kernel_array(pieces[1]))


def held(sigma) -> Held:
    """sigma (N, N m) held constant."""
    return Held(np.array(sigma, dtype=float))  # a copy: writable


def tabled(table) -> Tabled:
    """sigma interpolated linearly in the rows (t, sigma_1..6) of ``table``, held at its ends."""
    return Tabled(kernel_array(table))


def planned(m: Motion, allocation: Allocation, truth_matrix, t0: float) -> Planned:
    """The truth's thrust (``truth_matrix`` 6 x n) under the allocated force of the motion m
    flown from mission time t0."""
    return Planned(m, allocation, kernel_array(truth_matrix), float(t0))
