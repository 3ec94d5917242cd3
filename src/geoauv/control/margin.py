"""The latency a plan's LQR can take on a vehicle: its delay margin, checked before a flight.

At each checked step k the loop is frozen: the vehicle's error dynamics linearised at the
plan's (R_p, xi_p) and discretised at the feedback sample h = dt / sub (ZOH, eq. (2.2)
through :func:`geoauv.control.lqr.linear_models`), the command du = -K_k e' computed from
the error e = e(t_k - L) seen ``lag`` samples before the step and held for the step. Without
the predictor e' = e; with it (``--predict``) e' is the kernel's prediction
(:func:`geoauv.core.laws.predicted_error`): e + f (Ad e + Bd du_prev + G c x - e), f = lag /
sub, made with the *model's* error models of the step and the responsiveness c the
disturbance observer learns on the flown vehicle (:func:`learnt_excess`), while the error
itself evolves by the *flown vehicle's* models (the mismatch the margin must survive). The
command of a flight with jitter J arrives ceil(J / h) samples into its step, the previous one
held until then (the latest arrival: a random one switches between such loops, which this
frozen check does not prove stable). The error is seen as it was at t_k - L, also on
onboard feedback where the Kalman filter has a rate no gyro measures (the one-axis gyro's
roll and pitch, from the tilt): its model is the flown vehicle's there (``--identified``,
else the plan's model, whose inertia the learnt c corrects only on the gyro's axes), it
predicts over the interval its readings span under the thrust that acted
(:func:`geoauv.core.laws.lagged_thrust`) and subtracts from the accelerometer the thrust
acting when it read (:func:`geoauv.core.laws.acting_thrust`), so its estimation error does
not depend on the commands or the latency (the separation principle): the latency acts on
the loop of the error itself (docs/control.md, "Latency"; tests/test_margin.py carries the
filter in the frozen loop as a second method: it takes at least the latencies this loop
does). The map of one command step on (e_s, e_{s-1}, ..., e_{s-lag}, du_prev) is linear;
the loop is stable while its spectral radius is below 1. The delay margin is the largest
latency (a whole number of samples) stable at every checked step; a flight whose latency
exceeds ``MARGIN_SHARE`` of it is refused (``mission run``, ``plan``, ``mission fly``,
``robust``) and warned of (a direct :func:`geoauv.control.flight.fly`).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from numpy.typing import NDArray

from geoauv.control.lqr import linear_models
from geoauv.core import laws
from geoauv.core.laws import EXCESS_RANGE
from geoauv.errors import InputError
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]
MARGIN_SHARE = 1.0  # a latency beyond the delay margin is refused (the LAUV at 50 ms, beyond
# its 30 ms, stays within 0.2 deg on mission 1 but its loop is unstable: a 1e-16 change
# grows to 1e-2 in 300 steps, tests/test_core.py)
CHECKS = 12  # steps of the plan checked, evenly spread
MAX_LAG_S = 0.5  # the search goes no further
STABLE = 1.005  # spectral radius of a command step: 1 is the modes no feedback acts on
# (onboard: the horizontal position); the frozen loop of a turning plan shows slow modes up
# to 1.001 at no latency (a doubling in 35 s), while a latency the loop cannot take gives
# 1.14 (mission 3, 50 ms)


def _radius(ad: Array, bd: Array, gain: Array, sub: int, lag: int,
            predictor: tuple[Array, Array] | None = None, late: int = 0) -> float:
    """Spectral radius of one command step of the frozen loop (error models ``ad`` (n, n),
    ``bd`` (n, m) at the sample period h, gain K (m, n)) with the command from ``lag``
    samples back; ``predictor`` (P_e (n, n), P_u (n, m)): the command acts on P_e e + P_u
    du_prev (the previous command), not on e; ``late``: the command arrives that many samples
    into its step, the previous one held until then (the link's jitter)."""
    n, m = bd.shape
    blocks = lag + 1
    size = n * blocks + m  # e_s, e_{s-1}, ..., e_{s-lag}, du_prev
    start = np.eye(size)
    seen, previous = start[n * lag:n * (lag + 1)], start[-m:]
    acted = seen if predictor is None else predictor[0] @ seen + predictor[1] @ previous
    u = -gain @ acted
    history = start[:n * blocks]
    for i in range(sub):
        held = previous if i < late else u
        history = np.vstack((ad @ history[:n] + bd @ held, history[:-n]))
    return float(np.max(np.abs(np.linalg.eigvals(np.vstack((history, u))))))


def learnt_excess(tracker, vehicle: Vehicle) -> Array:
    """The responsiveness c (6, body axes) the disturbance observer learns on ``vehicle``:
    (G_vehicle^-1)_aa / (G_model^-1)_aa - 1 within EXCESS_RANGE on the axes it estimates,
    the c given it elsewhere (``settings.given_excess``; 0 without: the vehicle's own is not
    what the flight knows), and the same learnt c on the axes the Kalman filter learns it
    and hands it to the command (``--learn-inertia``, :func:`filter_learnt`); zeros without
    the observer."""
    observer = tracker.disturbance
    if observer is None:
        return np.zeros(6)
    low, high = EXCESS_RANGE
    c = np.diag(vehicle.metric_inverse) / np.diag(tracker.model.metric_inverse) - 1.0
    given = np.zeros(6) if observer.given is None else observer.given
    return np.clip(c, low, high) * np.maximum(observer.mask, filter_learnt(tracker)) + given


def filter_learnt(tracker) -> Array:
    """1.0 on the body axes (6) whose responsiveness the onboard Kalman filter learns
    (``settings.learn_inertia``: pitch where no gyro measures it), 0 elsewhere."""
    axes = np.zeros(6)
    observer = getattr(tracker, "observer", None)
    if observer is not None:
        axes[3:] = observer.models.learn
    return axes


def learnt_gains(tracker, vehicle: Vehicle) -> Array:
    """The LQR gains as the disturbance observer leaves them on ``vehicle``: the rate part
    T K_delta e_delta scaled by 1 / sqrt(1 + max(c, 0)) per body axis (c: :func:`learnt_excess`);
    the designed gains without the observer."""
    gain = np.array(tracker.gain, dtype=float)
    if tracker.disturbance is None:
        return gain
    scale = 1.0 / np.sqrt(1.0 + np.maximum(learnt_excess(tracker, vehicle), 0.0))
    t = np.asarray(tracker.allocator.matrix, dtype=float)
    gain[:, :, 6:] = np.linalg.pinv(t) @ (scale[:, None] * t) @ gain[:, :, 6:]
    return gain


def predictor_map(models: laws.Disturbance, excess: Array, j: int,
                  fraction: float) -> tuple[Array, Array]:
    """The latency predictor of step j as a linear map, (P_e (12, 12), P_u (12, n)):
    :func:`geoauv.core.laws.predicted_error` evaluated on unit errors and unit corrections
    with the learnt ``excess`` c and no disturbance d, less its value at zero (the plan's
    drift f_j, which does not act on stability)."""
    state = laws.disturbance_state()
    state.excess[:] = excess
    n = models.bd.shape[2]

    def predicted(e: Array, du: Array) -> Array:
        return laws.predicted_error(models, state, e, j, du, fraction)

    zero_e, zero_u = np.zeros(12), np.zeros(n)
    base = predicted(zero_e, zero_u)
    p_e = np.column_stack([predicted(np.eye(12)[i], zero_u) - base for i in range(12)])
    p_u = np.column_stack([predicted(zero_e, np.eye(n)[i]) - base for i in range(n)])
    return p_e, p_u


def checked_steps(tracker) -> Array:
    """The CHECKS steps of the plan the margin freezes the loop at, evenly spread."""
    return np.unique(np.linspace(0, tracker.steps - 1, CHECKS).astype(int))


def delay_margin(tracker, vehicle: Vehicle, sub: int) -> float:
    """The largest latency (s, in samples of dt / sub) at which the tracker's LQR (with the
    disturbance observer's learnt scaling, :func:`learnt_gains`, and, with
    ``settings.predict``, the latency predictor, :func:`predictor_map`) keeps the frozen
    loop on ``vehicle`` stable at the :func:`checked_steps`; 0 when even no latency is
    stable (:func:`loop_radius` tells the two apart). The search doubles the latency from one
    sample until the loop is unstable (at most MAX_LAG_S), then halves the interval: the
    largest matrix it builds is about twice the margin's, not MAX_LAG_S's."""
    h = tracker.dt / sub
    radius = _radius_of(tracker, vehicle, sub)

    def stable(lag: int) -> bool:
        return radius(lag) < STABLE

    if not stable(0):
        return 0.0
    top, low, high = max(1, int(round(MAX_LAG_S / h))), 0, 1
    while stable(high):  # doubling: the frozen loop's matrix grows with the lag
        if high == top:
            return top * h
        low, high = high, min(2 * high, top)
    while high - low > 1:  # stable at low, not at high
        mid_lag = (low + high) // 2
        low, high = (mid_lag, high) if stable(mid_lag) else (low, mid_lag)
    return low * h


def covers(tracker, vehicle: Vehicle, sub: int, latency_s: float) -> bool:
    """Whether the frozen loop of :func:`delay_margin` is stable at every whole number of
    samples (dt / sub) of latency up to ``latency_s``: the margin covers it, checked at
    those few latencies alone (the margin's search reaches MAX_LAG_S)."""
    radius = _radius_of(tracker, vehicle, sub)
    top = int(math.floor(latency_s / (tracker.dt / sub) + 1e-9))
    return all(radius(lag) < STABLE for lag in range(top + 1))


def loop_radius(tracker, vehicle: Vehicle, sub: int, lag: int = 0) -> float:
    """The largest spectral radius over the :func:`checked_steps` of the frozen loop with
    ``lag`` samples of latency (the loop is stable below STABLE)."""
    return _radius_of(tracker, vehicle, sub)(lag)


def _radius_of(tracker, vehicle: Vehicle, sub: int):
    """lag -> the largest spectral radius of the frozen loop over the checked steps."""
    gain = learnt_gains(tracker, vehicle)
    steps = checked_steps(tracker)
    mid = tracker.t[steps] + 0.5 * tracker.dt
    plan = tracker.plan
    rotations = np.array([plan.pose(x)[:3, :3] for x in mid])
    twists = np.array([plan.body_velocity(x) for x in mid])
    h = tracker.dt / sub
    ad, bd, _ = linear_models(vehicle, rotations, twists, h)
    late = min(sub, math.ceil(tracker.settings.jitter_s / h - 1e-9))  # the latest arrival
    predicts = tracker.settings.predict and tracker.disturbance is not None
    excess = learnt_excess(tracker, vehicle)

    def radius(lag: int) -> float:
        largest = 0.0
        for j, k in enumerate(steps):
            predictor = (predictor_map(tracker.disturbance.models, excess, int(k), lag / sub)
                         if predicts and lag else None)
            largest = max(largest, _radius(ad[j], bd[j], gain[k], sub, lag, predictor,
                                           late))
        return largest

    return radius


def refusal(tracker, vehicle: Vehicle, latency_s: float, sub: int) -> tuple[float | None, str]:
    """(the delay margin (s), the line that refuses ``latency_s`` beyond MARGIN_SHARE of it,
    or ""); (None, "") for a flight without LQR or latency."""
    if tracker.gain is None or latency_s <= 0.0:
        return None, ""
    margin = delay_margin(tracker, vehicle, sub)
    if latency_s <= MARGIN_SHARE * margin + 1e-12:
        return margin, ""
    how = " with the latency predictor" if tracker.settings.predict else ""
    if margin == 0.0 and (radius := loop_radius(tracker, vehicle, sub)) >= STABLE:
        return margin, (f"this plan's LQR{how} on {vehicle.name} is unstable even without "
                        f"latency (delay margin 0 s: spectral radius {radius:.3g} of the "
                        f"frozen loop, stable below {STABLE:g})")
    share = "" if MARGIN_SHARE == 1.0 else f"{MARGIN_SHARE:g} x "
    return margin, (f"beyond {share}the delay margin {margin:g} s of this plan's LQR{how} "
                    f"on {vehicle.name} (the frozen loop at {len(checked_steps(tracker))} "
                    "steps of the plan)")


def check_latency(tracker, vehicle: Vehicle, latency_s: float, sub: int) -> float | None:
    """The delay margin (s) of an LQR flight with ``latency_s`` on ``vehicle``; an InputError
    naming the latency and the margin when the latency is beyond MARGIN_SHARE of it. None
    for a flight without LQR or latency."""
    margin, line = refusal(tracker, vehicle, latency_s, sub)
    if line:  # "latency_s = 0.03: beyond ...", the CLI "--latency 0.03: beyond ..."
        raise InputError(f"{line}; not flown", field="latency_s", value=latency_s)
    return margin


class MarginWarning(UserWarning):
    """A flight flown with a latency beyond its delay margin (a direct Python call)."""


def warn_beyond_margin(tracker, vehicle: Vehicle, latency_s: float, sub: int) -> None:
    """One MarginWarning naming the field ``latency_s``, its value and the margin when the
    latency is beyond MARGIN_SHARE of it; nothing otherwise (a library call flies anyway:
    the commands refuse, :func:`check_latency`)."""
    _, line = refusal(tracker, vehicle, latency_s, sub)
    if line:
        warnings.warn(f"latency_s = {latency_s!r}: {line}; flown anyway", MarginWarning,
                      stacklevel=3)


def feedback_samples(rate_hz: float) -> int:
    """Feedback samples per command step (the telemetry's 100 Hz at ``rate_hz``)."""
    from geoauv.sensing.models import TELEMETRY_HZ

    return max(1, round(TELEMETRY_HZ / rate_hz))
