"""The command-rate flight, compiled: every 1/rate s the controller reads what it sees of the
truth vehicle (its state ``lag`` samples ago, its pose times exp(wiggle) for feedback noise),
commands u (:mod:`geoauv.core.laws`), the truth's thrusters deliver it within their own limits
``delays[k]`` s into the step (jitter: the previous thrust is held until then), and the truth
integrates eq. (2.2) under that thrust (:func:`geoauv.core.integrator.dop853`), sampled
``sub`` times a step.

With onboard feedback (``Feedback.onboard.on``) the controller sees instead what the onboard
sensors and the estimator make of each sample (:mod:`geoauv.core.onboard`: the gyro, the
accelerometer, the depth sensor with their errors and the draws made before the flight),
and LQR the Kalman filter's error estimate (:mod:`geoauv.core.kalman`).

:func:`geoauv.control.flight.fly` builds the tuples; its Python loop, the reference
(GEOAUV_REFERENCE=1), flies the same laws and kernels around scipy's integrator.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from geoauv.core import kalman, onboard
from geoauv.core.allocation import Curves, mat_vec, powers_thrust, quantise
from geoauv.core.forcing import Held
from geoauv.core.integrator import OK, dop853
from geoauv.core.laws import (
    LQR,
    OPEN,
    acting_thrust,
    deliver,
    expected_correction,
    lagged_thrust,
    lqr_force,
    observe,
    pd_force,
    predicted_error,
    send,
    take_excess,
)
from geoauv.core.lie import exp, exp_coefficients, hat3, product, quat_matrix, tracking_error
from geoauv.core.rigid_body import Body, dynamics

Array = NDArray[np.float64]


class Schedule(NamedTuple):
    """The command steps and the feedback samples within them."""

    t: Array  # (K+1,) step times, s
    dt: float  # the command period, s
    sub: int  # feedback samples a step
    delays: Array  # (K,) each command's arrival after its step begins, s


class Onboard(NamedTuple):
    """Onboard feedback: the sensors and the estimate's state, and for LQR the Kalman filter
    with the planning model it predicts by (``on`` False: the truth is seen)."""

    on: bool
    sensors: onboard.Sensors
    state: onboard.SensorState
    kalman: kalman.Kalman
    filter: kalman.KalmanState
    model: Body  # the vehicle the Kalman filter predicts with (the model or an identified one)


class Feedback(NamedTuple):
    """The plan at the feedback samples (every 1/sub of a step) and what is seen of the
    truth there."""

    plan_pose: Array  # (S, 4, 4)
    plan_twist: Array  # (S, 6)
    wiggles: Array  # (S, 6) pose noise (v m, w rad) in body axes; (0, 6): none
    lag: int  # samples between the state seen and the command (latency)
    onboard: Onboard
    predict: bool = False  # LQR acts on the error predicted over the lag
    # (:func:`geoauv.core.laws.predicted_error`)


class Truth(NamedTuple):
    """The flown vehicle: its body, thrusters (with their efficiencies) and limits."""

    body: Body
    matrix: Array  # (6, n)
    low: Array  # (n,) N
    high: Array
    held: Held  # a Held forcing whose sigma the loop sets for each piece of a step
    curves: Curves  # its motor curves (what quantised powers give)


@njit(cache=True)
def perturb(rot, position, wiggle):
    """(R', p') of the pose (R, p) exp(wiggle), wiggle = (v, w) in body axes: R' = R exp(w^),
    p' = p + R (I + B S + C S^2) v."""
    w = wiggle[3:6]
    a, b, c = exp_coefficients(np.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2))
    s = hat3(w)
    s2 = s @ s
    eye = np.eye(3)
    v = np.ascontiguousarray(wiggle[:3])
    return rot @ (eye + a * s + b * s2), position + rot @ ((eye + b * s + c * s2) @ v)


@njit(cache=True)
def _seen_pose(y, wiggles, i):
    """The pose (R, p) the controller sees of the sampled state y (sample i), with its pose
    noise ``wiggles`` (:class:`Feedback`)."""
    rot, position = quat_matrix(y[3:7]), y[:3].copy()
    if wiggles.shape[0] > 0:
        rot, position = perturb(rot, position, wiggles[i])
    return rot, position


@njit(cache=True)
def _seen(onboard_on, seen, views, wiggles, i):
    """(R, p, body twist) the controller sees at sample i: the onboard estimate (``views``,
    ``onboard_on``), or the truth's with its pose noise ``wiggles``. Handed only what it
    reads, not the whole :class:`Feedback`: each array handed to a kernel counts a
    reference (issue 25)."""
    if onboard_on:
        pose = views[0][i]
        return (np.ascontiguousarray(pose[:3, :3]), pose[:3, 3].copy(), views[1][i].copy())
    rot, position = _seen_pose(seen[i], wiggles, i)
    return rot, position, seen[i, 7:13].copy()


@njit(cache=True)
def _filtered(ctrl, feedback, at, views, history, jitter):
    """The Kalman filter's error e (12) at sample i for step k (``at`` = (k, i, sub)):
    predicted over the step since the last command under the thrust applied (the planning
    model's flight, :func:`geoauv.core.kalman.propagate`), then corrected by sample i's
    readings less the acceleration the model expects under the thrust acting when they were
    read (:func:`acting_thrust`). Behind a latency (i before the step) the step predicted is
    the one the readings span, [t_{k-1} - L, t_k - L], under the thrust that acted over it
    (:func:`lagged_thrust`); where the filter learns a responsiveness (``kal.learn``) its
    regressors come from the same flight without the model's rotational drag
    (:func:`geoauv.core.kalman.responses`)."""
    k, i, sub = at
    onb = feedback.onboard
    kal, fst = onb.kalman, onb.filter
    poses, twists = feedback.plan_pose, feedback.plan_twist
    accel = np.zeros(3)
    if k >= 1:
        last = history[1][k - 1]
        felt = last  # the thrust acting when sample i was read (the accelerometer's)
        du = last - ctrl.feedforward[k - 1]
        s0, s1 = (k - 1) * sub, k * sub
        lag = k * sub - i
        if lag > 0 and s0 >= lag:
            acting = np.empty(last.size)
            if lagged_thrust(ctrl.feedforward, history[0], k, lag / sub, jitter, acting, du):
                last, s0, s1 = acting, s0 - lag, s1 - lag
                felt = np.empty(last.size)
                if not acting_thrust(ctrl.feedforward, history[0], k, lag / sub, jitter,
                                     felt):
                    felt = acting
        sigma = np.empty(6)
        mat_vec(ctrl.matrix, last, sigma)
        prior, learnt = np.empty(12), np.zeros(9)
        start, end = (poses[s0], twists[s0]), (poses[s1], twists[s1])
        ok = kalman.propagate(onb.model, sigma, fst.x, start, end, kal.dt, prior)
        if ok and kal.learn.sum() > 0.0:
            kalman.responses(onb.model, sigma, fst.x, start, end, kal.dt, prior, learnt)
        kalman.predict(kal, fst, k - 1, du, prior, ok, np.ascontiguousarray(twists[s0, 3:]),
                       (learnt[:3], learnt[3:6], learnt[6:]))
        e = fst.x
        kalman.own_acceleration(onb.model, ctrl.matrix, felt, product(poses[i], exp(e[:6])),
                                twists[i] + e[6:], accel)
    kalman.correct(kal, fst, poses[i], twists[i], views[2][i], views[3][i], views[4][i], accel)
    return fst.x.copy()


@njit(cache=True)
def _command(ctrl, obs, st, at, seen, views, feedback, history):
    """u (N) of step k from sample i (``at`` = (k, i, sub)) of ``seen`` (or of the onboard
    ``views``); ``history`` = (corrections, commands) of the steps before."""
    k, i, sub = at
    u = ctrl.feedforward[k].copy()
    if ctrl.kind == OPEN:
        return u
    rot, position, twist = _seen(feedback.onboard.on, seen, views, feedback.wiggles, i)
    sigma = np.empty(6)
    if ctrl.kind == LQR:
        if feedback.onboard.on:
            e = _filtered(ctrl, feedback, at, views, history, obs.jitter)
            take_excess(st, feedback.onboard.filter.excess, feedback.onboard.kalman.learn)
        else:
            e = np.empty(12)
            tracking_error(feedback.plan_pose[i], feedback.plan_twist[i], rot, position, twist,
                           e)
        observed = obs.gain > 0.0
        if observed:
            du = np.empty(u.size)
            known = expected_correction(history[0], k, (k * sub - i) / sub, obs.jitter, du)
            observe(obs, st, k, e, du, known, (k * sub - i) / sub)
        if feedback.predict and observed and k >= 1 and i < k * sub:
            e = predicted_error(obs, st, e, k - 1, history[0][k - 1], (k * sub - i) / sub)
        lqr_force(ctrl, k, e, st, observed, sigma)
    else:
        pose = np.eye(4)
        pose[:3, :3] = rot
        pose[:3, 3] = position
        mat_vec(ctrl.matrix, u, sigma)
        correction = np.empty(6)
        pd_force(ctrl.metric, ctrl.pd, feedback.plan_pose[i], feedback.plan_twist[i], pose,
                 twist, correction)
        sigma += correction
    send(ctrl, sigma, u)
    return u


@njit(cache=True)
def _sense(onb, plan, seen, views, span, times, flown):
    """The onboard sensors and estimate ``onb`` = (Sensors, SensorState) read the samples
    seen[span[0]:span[1]] (times ``times``, flown by ``flown`` = (body, sigma held)); the
    estimate goes into ``views`` at the samples a command reads (s = k sub - lag, ``span`` =
    (first, end, sub, lag)), ``plan`` = (the plan's poses, twists) at the samples. Only the
    arrays read are handed over: each one handed to a kernel counts a reference (issue 25)."""
    sensors, state = onb
    body, sigma = flown
    first, end, sub, lag = span
    rate = np.empty(13)
    row = sensors.calibration + first
    for j in range(end - first):
        s = first + j
        dynamics(seen[s], body, sigma, rate)
        # nu_dot as floats, the sample read where it is used: held in a name over update's
        # branches, an array counts a reference at each sample
        onboard.update(sensors, state, times[j], seen[s], (rate[7], rate[8], rate[9]), row + j)
        if (s + lag) % sub == 0:
            _view(state, plan, views, s)


@njit(cache=True)
def _view(state, plan, views, s):
    """The estimate (pose, twist) and the raw readings (depth, gyro, force) at sample s;
    ``plan`` = (the plan's poses, twists) at the samples."""
    onboard.estimate(state, plan[0][s], plan[1][s], views[0][s], views[1][s])
    views[2][s] = state.scalars[0]
    views[3][s] = state.gyro
    views[4][s] = state.force


@njit(cache=True)
def _calibrate(feedback, y0, views):
    """Held still at y0 for the calibration (its samples at the telemetry rate before the
    flight's t = 0), then sample 0 read at t = 0."""
    onb = feedback.onboard
    if not onb.on:
        return
    still = (0.0, 0.0, 0.0)  # nu_dot, as floats (:func:`_sense`)
    n = onb.sensors.calibration
    for j in range(n):
        onboard.update(onb.sensors, onb.state, j / onboard.TELEMETRY_HZ - n / onboard.TELEMETRY_HZ,
                       y0, still, j)
    onboard.update(onb.sensors, onb.state, 0.0, y0, still, n)
    _view(onb.state, (feedback.plan_pose, feedback.plan_twist), views, 0)


@njit(cache=True)
def _hold(y, span, t_eval, flown, tol, seen, first):
    """Integrate from (span[0], y) to span[1] the truth ``flown`` = (body, Held forcing), the
    samples at t_eval written to seen[first:]; (True, state at span[1]), or (False, y) when
    it failed."""
    t_all = np.empty(t_eval.size + 1)
    t_all[:t_eval.size] = t_eval
    t_all[t_eval.size] = span[1]
    # bool(False): a plain flag, as simulate's callers pass it (a literal False would make
    # numba compile DOP853 a second time for the same forcing, about a minute at set-up)
    ys, count, status, _, _, _ = dop853(y, span[0], span[1], t_all, tol, bool(False),  # noqa: UP018
                                        flown[0], flown[1])
    if status != OK or count != t_all.size:
        return False, y
    for j in range(t_eval.size):
        seen[first + j] = ys[j]
    return True, ys[t_eval.size].copy()


@njit(cache=True)
def _views(samples):
    """The onboard estimate at each sample: (pose (S, 4, 4), twist (S, 6), depth (S,),
    gyro (S, 3), force (S, 3))."""
    return (np.zeros((samples, 4, 4)), np.zeros((samples, 6)), np.zeros(samples),
            np.zeros((samples, 3)), np.zeros((samples, 3)))


@njit(cache=True)
def fly(y0, schedule, feedback, truth, ctrl, obs, st, tol):
    """Fly the steps [t_k, t_k+1) from the state y0 (r, q, xi).

    With ``ctrl.quantize`` the commands are whole NXT powers by error diffusion, and the
    truth delivers what they give on its own curves. Returns (states (K+1, 13), commands
    (K, n), delivered (K, n), saturated (K,), powers (K, n), status): status 0, or k + 1
    when the integration of step k failed."""
    t, sub = schedule.t, schedule.sub
    steps, n = ctrl.feedforward.shape
    states = np.zeros((steps + 1, 13))
    seen = np.zeros((steps * sub + 1, 13))
    views = _views(steps * sub + 1 if feedback.onboard.on else 0)
    commands, delivered = np.zeros((steps, n)), np.zeros((steps, n))
    corrections = np.full((steps, n), np.nan)
    saturated = np.zeros(steps, dtype=np.bool_)
    powers, carried = np.zeros((steps, n), dtype=np.int64), np.zeros(n)
    states[0], seen[0] = y0, y0
    _calibrate(feedback, y0, views)
    # what the onboard sensors read, taken out of the tuples once (:func:`_sense`)
    sensing, lag = feedback.onboard.on, feedback.lag
    onb = (feedback.onboard.sensors, feedback.onboard.state)
    plan = (feedback.plan_pose, feedback.plan_twist)
    flown, sensed = (truth.body, truth.held), (truth.body, truth.held.sigma)
    acting = truth.held.sigma  # read once: a read inside the loop counts a reference a step
    y = y0.copy()
    sigma, held = np.empty(6), np.zeros(6)  # nothing arrives before the first command
    t_eval = np.empty(sub)
    for k in range(steps):
        i = max(0, k * sub - feedback.lag)
        u = _command(ctrl, obs, st, (k, i, sub), seen, views, feedback, (corrections, commands))
        applied = u
        if ctrl.quantize:
            quantise(ctrl.curves, u, carried, powers[k])
            applied = np.empty(n)
            powers_thrust(truth.curves, powers[k], applied)
        commands[k] = u
        corrections[k] = u - ctrl.feedforward[k]
        a = ctrl.allocation
        saturated[k] = deliver(u, applied, a.low, a.high, truth.low, truth.high, delivered[k])
        mat_vec(truth.matrix, delivered[k], sigma)
        for j in range(sub):
            t_eval[j] = min(t[k] + schedule.dt * (j + 1) / sub, t[k + 1])
        arrive = min(t[k] + schedule.delays[k], t[k + 1])
        early = 0  # samples before the command arrives (under the held thrust)
        if arrive > t[k]:
            while early < sub and t_eval[early] <= arrive:
                early += 1
            acting[:] = held
            ok, y = _hold(y, (t[k], arrive), t_eval[:early], flown, tol, seen, k * sub + 1)
            if not ok:
                return states, commands, delivered, saturated, powers, k + 1
            if sensing:
                _sense(onb, plan, seen, views, (k * sub + 1, k * sub + 1 + early, sub, lag),
                       t_eval, sensed)
        if arrive < t[k + 1]:
            acting[:] = sigma
            ok, y = _hold(y, (arrive, t[k + 1]), t_eval[early:], flown, tol, seen,
                          k * sub + 1 + early)
            if not ok:
                return states, commands, delivered, saturated, powers, k + 1
            if sensing:
                _sense(onb, plan, seen, views, (k * sub + 1 + early, (k + 1) * sub + 1, sub,
                                                lag), t_eval[early:], sensed)
        held[:] = sigma
        states[k + 1] = y
    return states, commands, delivered, saturated, powers, 0

