"""The control laws of a command step, once for the compiled loop and for the Python trackers
(:class:`geoauv.control.flight.Tracker`): LQR with the disturbance observer, the geometric PD,
the allocation of their force and what the truth's thrusters deliver.

Each step's command is u = clip(bounded(T u_ff + sigma_fb)), T the model's thruster matrix,
u_ff the plan's feedforward (docs/control.md):

* LQR: sigma_fb = -T K_k e, e = (log(g_p^-1 g), xi - xi_p); with the disturbance observer
  (:func:`observe`) -T K_eta eta - (T K_delta delta) / sqrt(1 + max(c, 0))
  - M d (1 + c) / ((1 + c)^2 + V) - M s a_k / (1 + c) - M alpha_k c / (1 + c) (V the
  variance of c, :func:`excess_doubt`; a_k the feedforward's rotational-drag
  acceleration, alpha_k the plan's mean acceleration over step k; c >= 0 in the last);
* PD (:func:`pd_force`): attitude on the SO(3) log error, depth and surge, each a critically
  damped loop on the vehicle's own inertia.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from geoauv.core.allocation import Allocation, Curves, bounded, mat_vec
from geoauv.core.lie import rotation_log

Array = NDArray[np.float64]
OPEN, LQR, PD = 0, 1, 2  # Controller.kind
SATURATION = 0.999  # a thrust at >= 99.9 % of its limit counts as saturated
# The disturbance observer's responsiveness estimate (explained in
# geoauv.control.disturbance):
EXCESS_FORGETTING = 0.98  # per step: the responsiveness of the last ~50 steps (2.5 s at 20 Hz)
EXCESS_PRIOR = 10.0  # the least-squares variance of c at the start
EXCESS_SPREAD_MAX = 1e3  # its bound while nothing excites an axis
EXCESS_RANGE = (-0.9, 20.0)  # c: the vehicle responds 0.1 to 21 times as the model says
DRAG_SCALE_RANGE = (-20.0, 21.0)  # s: (1 + c) (1 - D_vehicle / D_model) within it
DRAG_SCALE_START = (1.0, 1.0)  # s and its least-squares variance at the start on a rotation
# axis the observer learns: none of the model's rotational drag, which the LQR and the filter
# do not count on either (the Kalman filter's start, geoauv.control.observer.EXCESS_PRIOR and
# LEARNT_DRAG_SHARE); from s = 0 with EXCESS_PRIOR the route's first turn taught the yaw
# c = -0.90 in four steps on lauv-as-built (docs/control.md, "The drag share starts as the
# filter's")
DRAG_SPREAD_MAX = 3.0  # the least-squares variance of s after its first step on the other
# axes (from EXCESS_PRIOR; not forgotten: s is a constant of the vehicle)


class Controller(NamedTuple):
    """One plan's controller at its command steps k (n thrusters, K steps)."""

    kind: int  # OPEN, LQR or PD
    feedforward: Array  # u_ff (K, n), N
    gain: Array  # LQR gains K_k (K, n, 12); (1, n, 12) zeros for the others
    matrix: Array  # the model's thruster matrix T (6, n)
    metric: Array  # the model's G (6, 6)
    allocation: Allocation  # the model's limits
    pd: tuple[float, float, float, float]  # PD natural frequencies (attitude, depth, surge)
    # rad/s and damping ratio (floats: passed by value, with no reference count)
    quantize: bool  # send whole NXT powers (error diffusion through the model's curves)
    curves: Curves  # the model's motor curves
    inertial: Array  # LQR: M a_k (K, 6), the model's force for the plan's mean acceleration
    # over step k (body axes); (1, 6) zeros for the others


class Disturbance(NamedTuple):
    """The disturbance observer's error models over the steps and its settings."""

    ad: Array  # Ad_j (K, 12, 12)
    bd: Array  # Bd_j (K, 12, n)
    inverse: Array  # G_j^-1 (K, 6, 6)
    drift: Array  # f_j (K, 12), the plan's own drift over step j
    mask: Array  # 1 on the body axes observed, 0 elsewhere (6,)
    gain: float  # in [0, 1], 0: off
    dragging: Array  # a_j (K, 6), the model's acceleration M^-1 of the rotational drag in
    # the feedforward of step j (what the design does not count on; zeros: none)
    jitter: float = 0.0  # J / dt: a command arrives a uniform [0, J) late, at most a step


class DisturbanceState(NamedTuple):
    """What the disturbance observer has learnt (arrays, changed in place)."""

    estimate: Array  # d (6), m/s^2 and rad/s^2
    excess: Array  # c (6): the vehicle gives (1 + c) x the model's response (learnt on the
    # axes observed, as given at the start elsewhere: :func:`disturbance_state`)
    spread: Array  # the least-squares variance of c (6)
    before: Array  # (3, 6): raw d, x and a of the step before
    e_seen: Array  # the error seen at the last step (12)
    steps: Array  # (2,): the last step seen (-2: none), whether ``before`` is known
    drag_scale: Array  # s (6): the vehicle shows s a_j beyond the model's prediction
    drag_spread: Array  # the least-squares variance of s (6)
    ahead: Array  # s a_k (6) of the step k last observed: cancelled with d
    cross: Array  # the least-squares covariance of c and s (6)
    noise: Array  # (2, 6): the forgotten sum of the squared innovations over their
    # predicted share (err^2 / den of :func:`_least_squares`) and the sum of the weights: the
    # least squares' noise scale, by which its spread is c's variance
    doubt: Array  # the variance of c the command is cautious with (6; :func:`excess_doubt`)


def disturbance_state(given: Array | None = None,
                      observed: Array | None = None) -> DisturbanceState:
    """A disturbance observer that has seen nothing; ``given`` (6): the responsiveness c it
    starts from (0 without), kept on the axes it does not observe (e.g. from an
    identification) and learnt from on the others; ``observed`` (6, 1 on the body axes it
    learns; None: none): there the drag share s starts at 1 with variance 1 on the rotation
    axes (DRAG_SCALE_START: none of the model's rotational drag), at 0 with EXCESS_PRIOR
    elsewhere."""
    excess = np.zeros(6) if given is None else np.array(given, dtype=float)
    scale, spread = np.zeros(6), np.full(6, EXCESS_PRIOR)
    if observed is not None:
        rotation = (np.arange(6) >= 3) & (np.asarray(observed) != 0.0)
        scale[rotation], spread[rotation] = DRAG_SCALE_START
    return DisturbanceState(np.zeros(6), excess, np.full(6, EXCESS_PRIOR),
                            np.zeros((3, 6)), np.zeros(12), np.array([-2.0, 0.0]),
                            scale, spread, np.zeros(6), np.zeros(6),
                            np.zeros((2, 6)), np.zeros(6))


@njit(cache=True)
def interval_correction(corrections, k, lag_steps, du):
    """du (N) applied over [t_{k-1} - L, t_k - L], L = ``lag_steps`` steps of latency: the
    step corrections (rows; NaN where no command was sent) weighted by their share of it.
    False when it reaches before the first step or over a step not sent."""
    m = int(np.floor(lag_steps + 1e-9))
    late = lag_steps - m if lag_steps - m > 1e-9 else 0.0
    j = k - 1 - m
    if j < 0 or (late > 0.0 and j < 1):
        return False
    for i in range(du.size):
        du[i] = (1.0 - late) * corrections[j, i]
        if late > 0.0:
            du[i] += late * corrections[j - 1, i]
        if np.isnan(du[i]):
            return False
    return True


@njit(cache=True)
def expected_correction(corrections, k, lag_steps, jitter_steps, du):
    """du (N) expected over [t_{k-1} - L, t_k - L] when each command arrives s late and is
    held until the next arrives, s = min(J u, 1) steps, u uniform in [0, 1), J =
    ``jitter_steps``: :func:`interval_correction` at the lag L + s averaged over s. A step's
    share of the interval is clip(its arrival) - clip(the next one's) on the interval, one
    arrival per term, so the average over independent arrivals is the average over one
    common s; the shares are linear in the lag between whole steps, so the average is
    exact as each whole-step piece of [L, L + min(J, 1)] evaluated at its midpoint times
    its length / J, plus (J - 1) / J at L + 1 when J > 1. False when one reaches before
    the first step or over a step not sent."""
    if jitter_steps <= 1e-9:
        return interval_correction(corrections, k, lag_steps, du)
    part = np.empty(du.size)
    du[:] = 0.0
    top, lo = min(jitter_steps, 1.0), 0.0
    while lo < top - 1e-12:
        hi = min(top, np.floor(lag_steps + lo + 1e-9) + 1.0 - lag_steps)  # next whole step
        if not interval_correction(corrections, k, lag_steps + 0.5 * (lo + hi), part):
            return False
        du += (hi - lo) / jitter_steps * part
        lo = hi
    if jitter_steps > 1.0:
        if not interval_correction(corrections, k, lag_steps + 1.0, part):
            return False
        du += (1.0 - 1.0 / jitter_steps) * part
    return True


@njit(cache=True)
def lagged_thrust(feedforward, corrections, k, lag_steps, jitter_steps, thrust, du):
    """The thrust (N) that acted over [t_{k-1} - L, t_k - L], the interval a latency of L =
    ``lag_steps`` steps puts between the readings of steps k - 1 and k, into ``thrust``, and
    its correction into ``du``: the feedforward and the correction rows each weighted by
    their expected share of it (:func:`expected_correction`, ``jitter_steps`` J / dt). The
    Kalman filter predicts over that interval with it: the readings it is corrected by were
    taken there. False (both left as they were) when it reaches before the first step or
    over a step not sent."""
    ff, dc = np.empty(thrust.size), np.empty(thrust.size)
    if not (expected_correction(feedforward, k, lag_steps, jitter_steps, ff)
            and expected_correction(corrections, k, lag_steps, jitter_steps, dc)):
        return False
    for j in range(thrust.size):
        thrust[j] = ff[j] + dc[j]
        du[j] = dc[j]
    return True


@njit(cache=True)
def acting_thrust(feedforward, corrections, k, lag_steps, jitter_steps, thrust):
    """The thrust (N) acting at t_k - L, the moment the readings of step k were taken
    (L = ``lag_steps`` steps), into ``thrust``: what the accelerometer felt there. Each
    command arrives s = min(J u, 1) steps late (J = ``jitter_steps``, u uniform in [0, 1))
    and the previous one acts until then, so the command acting is the one at the lag L + s
    without jitter, k - 1 - floor(L + s) (the older one at a whole step: a reading at a
    step's boundary is the end of the step before); over s it is k - 2 - m with
    probability w = max(0, 1 - (1 - (L - m)) / J), m = floor(L), else k - 1 - m. Without
    jitter, behind a whole number m of steps, it is command k - 1 - m; behind 0.6 step it
    is command k - 1, not the share 0.6 of k - 2 the interval has
    (:func:`lagged_thrust`). False (``thrust`` left as it was) before the first command or
    over a step not sent."""
    m = int(np.floor(lag_steps + 1e-9))
    late = lag_steps - m if lag_steps - m > 1e-9 else 0.0
    w = max(0.0, 1.0 - (1.0 - late) / jitter_steps) if jitter_steps > 1e-9 else 0.0
    j = k - 1 - m
    if j < 0 or (w > 0.0 and j < 1):
        return False
    out = np.empty(thrust.size)
    for i in range(thrust.size):
        out[i] = (1.0 - w) * (feedforward[j, i] + corrections[j, i])
        if w > 0.0:
            out[i] += w * (feedforward[j - 1, i] + corrections[j - 1, i])
        if np.isnan(out[i]):
            return False
    thrust[:] = out
    return True


@njit(cache=True)
def observe(obs, st, k, e, du, du_known, lag_steps):
    """Take the error e (12) seen at step k and the correction du (N) applied since step
    k - 1 (``du_known``), both ``lag_steps`` late; update d, c and s (docs in
    :mod:`geoauv.control.disturbance`).

    r = G^-1 (delta_k - (Ad e_{k-1} + Bd du + f)_delta) = d + c x + s a,
    x = G^-1 (Bd du)_delta, a the feedforward's rotational-drag acceleration
    (``obs.dragging``) over the same interval as du (:func:`expected_correction`: the
    feedforward is part of the command, late by the latency and the jitter as du is); c and
    s by least squares on r_k - r_{k-1} = c (x_k - x_{k-1}) + s (a_k - a_{k-1})
    (:func:`_least_squares`, on the axes observed: the others keep the c they started
    from), then d moves toward r - c x - s a by ``gain``; ``st.ahead`` = s a_k of step k,
    cancelled with d in its command. A step missed or an unknown du leaves them as they
    were."""
    seen_before = st.steps[0] == k - 1
    st.steps[0] = k
    e_before = st.e_seen.copy()
    st.e_seen[:] = e
    now = obs.dragging[min(k, obs.dragging.shape[0] - 1)]
    drag = np.empty(6)
    if not (obs.gain > 0.0 and seen_before and du_known
            and expected_correction(obs.dragging, k, lag_steps, obs.jitter, drag)):
        st.steps[1] = 0.0
        st.ahead[:] = st.drag_scale * now
        return
    j = k - 1
    bd = np.ascontiguousarray(obs.bd[j])
    inv = np.ascontiguousarray(obs.inverse[j])
    predicted = np.ascontiguousarray(obs.ad[j]) @ e_before + bd @ du + obs.drift[j]
    raw = inv @ (e[6:] - predicted[6:])
    x = inv @ (bd @ du)[6:]
    for a in range(6):
        if st.steps[1] != 0.0 and obs.mask[a] != 0.0:
            y, phi = raw[a] - st.before[0, a], x[a] - st.before[1, a]
            psi = drag[a] - st.before[2, a]
            _least_squares(st, a, y, phi, psi)
        st.before[0, a], st.before[1, a], st.before[2, a] = raw[a], x[a], drag[a]
        st.estimate[a] = st.estimate[a] + obs.gain * (
            (raw[a] - st.excess[a] * x[a] - st.drag_scale[a] * drag[a]) * obs.mask[a]
            - st.estimate[a])
    st.steps[1] = 1.0
    st.ahead[:] = st.drag_scale * now
    excess_doubt(st, obs.mask)


@njit(cache=True)
def excess_doubt(st, mask):
    """c's variance on each axis into ``st.doubt``, what :func:`lqr_force` is cautious with:
    the least squares' spread P times its noise scale, the forgotten mean of err^2 / den
    over its steps (:func:`_least_squares` is the Kalman filter of c whose measurement
    noise is that scale times the forgetting factor, and err^2 / den is its innovation
    over the innovation's predicted variance). While c is being learnt the innovations
    hold c's error too, so the doubt is large exactly then: on the as-built LAUV's pitch
    (c = 8.88, learnt from 0) 10-50 over the first steps, on a vehicle that is the model
    about 1e-3 of (1 + c)^2. With forgetting lambda, P times the noise is (1 + lambda)
    times the spread of c itself over white regressors (conservative). 0 off the axes
    observed (c given, or the Kalman filter's: :func:`take_excess`) and before the
    first least-squares step (nothing to scale P by: the command is as before)."""
    for a in range(6):
        if mask[a] == 0.0 or st.noise[1, a] <= 0.0:
            st.doubt[a] = 0.0
        else:
            st.doubt[a] = st.spread[a] * st.noise[0, a] / st.noise[1, a]


@njit(cache=True)
def take_excess(st, learnt, learn):
    """The responsiveness c and drag share s (``learnt`` = (c, s), 3 + 3) the Kalman filter
    learns on the rotation axes ``learn`` (3, 1.0 where it does:
    :func:`geoauv.core.kalman.predict`) into the observer's ``st.excess`` and
    ``st.drag_scale`` there (axes 3 + i; the observer's scale is (1 + c) s), for the
    command's rate scaling, inertial share and drag cancel."""
    for i in range(3):
        if learn[i] != 0.0:
            st.excess[3 + i] = learnt[i]
            st.drag_scale[3 + i] = (1.0 + learnt[i]) * learnt[3 + i]


@njit(cache=True)
def _least_squares(st, a, y, phi, psi):
    """One recursive least-squares step of y = c phi + s psi on axis a, c within
    EXCESS_RANGE and s within DRAG_SCALE_RANGE; the covariance P = (spread, cross; cross,
    drag_spread) updated in place. Gain k = P (phi, psi) / (lambda + (phi, psi) P (phi, psi)),
    P <- Lambda^-1/2 (P - k (phi, psi) P) Lambda^-1/2 with Lambda = diag(lambda, 1):
    forgetting (lambda = EXCESS_FORGETTING) in c's direction only, c's variance at most
    EXCESS_SPREAD_MAX. s, the vehicle's rotational drag against the model's, is a constant
    of the vehicle: its variance starts at DRAG_SCALE_START's on a rotation axis (1, with s
    at 1) and as c's elsewhere (EXCESS_PRIOR), is at most DRAG_SPREAD_MAX after the first
    step and only shrinks as turns excite it, so
    the long straight stretch between two turns does not wind it up, and the next turn's
    first step (a reversal changes a by twice the turn's) cannot throw s off. Without a
    (psi = 0, cross 0) it is c's one-parameter least squares as before."""
    pcc, pcs, pss = st.spread[a], st.cross[a], st.drag_spread[a]
    kc, ks = pcc * phi + pcs * psi, pcs * phi + pss * psi
    den = EXCESS_FORGETTING + phi * kc + psi * ks
    err = y - st.excess[a] * phi - st.drag_scale[a] * psi
    low, high = EXCESS_RANGE
    st.excess[a] = min(max(st.excess[a] + kc * err / den, low), high)
    low, high = DRAG_SCALE_RANGE
    st.drag_scale[a] = min(max(st.drag_scale[a] + ks * err / den, low), high)
    st.spread[a] = min((pcc - kc * kc / den) / EXCESS_FORGETTING, EXCESS_SPREAD_MAX)
    st.drag_spread[a] = min(pss - ks * ks / den, DRAG_SPREAD_MAX)
    st.cross[a] = (pcs - kc * ks / den) / np.sqrt(EXCESS_FORGETTING)
    st.noise[0, a] = EXCESS_FORGETTING * st.noise[0, a] + err * err / den
    st.noise[1, a] = EXCESS_FORGETTING * st.noise[1, a] + 1.0


@njit(cache=True)
def predicted_error(obs, st, e, j, du, fraction):
    """The latency predictor: the error e seen ``fraction`` of a step ago carried to now by
    what the disturbance observer has learnt -- step j's error model Ad_j e + Bd_j du + f_j
    (du the correction acting over the delay) plus the acceleration the model lacks,
    d + c x (x = G_j^-1 (Bd_j du)_delta, the model's response to du), as G_j (d + c x) on
    the velocity error; then e + fraction (that - e), first order in the delay. e itself
    when du is unknown (NaN: a step not sent)."""
    for v in du:
        if np.isnan(v):
            return e
    bd = np.ascontiguousarray(obs.bd[j])
    push = bd @ du
    step = np.ascontiguousarray(obs.ad[j]) @ e + push + obs.drift[j]
    inverse = np.ascontiguousarray(obs.inverse[j])
    x = inverse @ np.ascontiguousarray(push[6:])
    step[6:] += np.linalg.solve(inverse, st.estimate + st.excess * x
                                + st.drag_scale * obs.dragging[j])
    return e + fraction * (step - e)


@njit(cache=True, inline="always")
def cancelled(st):
    """The acceleration (6, m/s^2 and rad/s^2) whose force, -M times it, :func:`lqr_force`
    adds to cancel what the disturbance observer ``st`` found: d (1 + c) / ((1 + c)^2 + V)
    + s a_k / (1 + c) (V = ``st.doubt``, a_k = ``st.ahead``'s drag acceleration)."""
    one = 1.0 + st.excess
    return st.estimate * one / (one * one + st.doubt) + st.ahead / one


@njit(cache=True)
def lqr_force(ctrl, k, e, st, observed, sigma):
    """sigma (6) = T u_ff - T K_k e of step k; with the disturbance observer (``observed``,
    its state ``st``) the rate part scaled by 1 / sqrt(1 + max(c, 0)), -M s a_k / (1 + c)
    and the cautious cancel of d, -M d (1 + c) / ((1 + c)^2 + V), added, and c / (1 + c)
    (c >= 0) of the plan's inertial force M alpha_k taken off (what a vehicle answering
    1 + c times overdoes; :attr:`geoauv.control.disturbance.DisturbanceObserver.scale` says
    why the square root). The share (1 + c) / ((1 + c)^2 + V) of d, V = ``st.doubt`` the
    variance of c, is the one that minimises the expected square of what the vehicle is
    left with, E[(d - (1 + c_true) f d)^2] (f = E[1 + c] / E[(1 + c)^2]); with V = 0 it is
    1 / (1 + c). d is measured through the vehicle's answer to its own cancel, so a wrong c
    feeds back: d_{k+1} = d_true - f (c_true - c) d_k, which certainty (f = 1 / (1 + c))
    makes diverge when c_true - c > 1 + c (as-built pitch learnt from 0: 8.88), and the
    doubt keeps f (c_true - c) below 1 while c is learnt (docs/control.md, "The
    disturbance cancelled with caution")."""
    u_ff = ctrl.feedforward[k]
    gain = np.ascontiguousarray(ctrl.gain[k])
    if not observed:
        u = u_ff - gain @ e
        mat_vec(ctrl.matrix, u, sigma)
        return
    pose_part, rate_part, plan_part = np.empty(6), np.empty(6), np.empty(6)
    mat_vec(ctrl.matrix, np.ascontiguousarray(gain[:, :6]) @ e[:6], pose_part)
    mat_vec(ctrl.matrix, np.ascontiguousarray(gain[:, 6:]) @ e[6:], rate_part)
    mat_vec(ctrl.matrix, u_ff, plan_part)
    cancel = ctrl.metric @ cancelled(st)
    for a in range(6):
        c = max(st.excess[a], 0.0)
        scale = 1.0 / np.sqrt(1.0 + c)
        inertial = ctrl.inertial[k, a] * c / (1.0 + c)  # of the plan's part, what 1 + c overdoes
        sigma[a] = (plan_part[a] - inertial - (pose_part[a] + rate_part[a] * scale)
                    - cancel[a])


@njit(cache=True)
def pd_force(metric, pd, plan_pose, plan_twist, pose, twist, out):
    """The PD correction (6, body axes) of a pose (4x4) and body twist against the plan's:

        tau = -J (w_a^2 e_R + 2 zeta w_a e_Omega),      e_R = log(R_p^T R)
        F_z = -m_3 (w_d^2 e_z + 2 zeta w_d e_zdot)      along the inertial down axis
        F_1 = -m_1 (w_s^2 e_s + 2 zeta w_s e_nu1)       along the surge axis

    J, m_i from the diagonal of G; e_s the surge component of the position error in the
    plan's body axes; ``pd`` = (w_a, w_d, w_s, zeta)."""
    rot_p = np.ascontiguousarray(plan_pose[:3, :3])
    rot = np.ascontiguousarray(pose[:3, :3])
    wa, wd, ws, z = pd[0], pd[1], pd[2], pd[3]
    e_rot, _ = rotation_log(rot_p.T @ rot)
    for i in range(3):
        e_rate = twist[3 + i] - plan_twist[3 + i]
        out[3 + i] = -metric[3 + i, 3 + i] * (wa * wa * e_rot[i] + 2 * z * wa * e_rate)
    e_z = pose[2, 3] - plan_pose[2, 3]
    e_zdot = ((rot[2, 0] * twist[0] + rot[2, 1] * twist[1] + rot[2, 2] * twist[2])
              - (rot_p[2, 0] * plan_twist[0] + rot_p[2, 1] * plan_twist[1]
                 + rot_p[2, 2] * plan_twist[2]))
    down = -metric[2, 2] * (wd * wd * e_z + 2 * z * wd * e_zdot)
    e_s = 0.0
    for i in range(3):
        e_s += rot_p[i, 0] * (pose[i, 3] - plan_pose[i, 3])
    surge = -metric[0, 0] * (ws * ws * e_s + 2 * z * ws * (twist[0] - plan_twist[0]))
    for i in range(3):
        out[i] = rot[2, i] * down
    out[0] += surge


@njit(cache=True)
def send(ctrl, sigma, u):
    """u (N): sigma allocated within the model's limits (the least violation beyond them),
    then clipped to them: no command beyond a limit, ever."""
    a = ctrl.allocation
    bounded(sigma, a, u)
    for j in range(u.size):
        u[j] = min(max(u[j], a.low[j]), a.high[j])


@njit(cache=True)
def deliver(u, applied, model_low, model_high, truth_low, truth_high, delivered):
    """What the truth's thrusters make of the thrust ``applied`` for the command u (the
    same, or its quantised powers on the truth's curves): min(max(applied, low), high)
    within their own limits, into ``delivered``; True when u is at SATURATION of a model
    limit or the delivered thrust at SATURATION of a truth limit (a saturated step)."""
    sat, s = False, SATURATION
    for j in range(u.size):
        delivered[j] = min(max(applied[j], truth_low[j]), truth_high[j])
        if (u[j] >= s * model_high[j] or u[j] <= s * model_low[j]
                or delivered[j] >= s * truth_high[j] or delivered[j] <= s * truth_low[j]):
            sat = True
    return sat
