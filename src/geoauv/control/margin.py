"""The latency a plan's LQR can take on a vehicle: its delay margin, checked before a flight.

At each checked step k the loop is frozen: the vehicle's error dynamics linearised at the
plan's (R_p, xi_p) and discretised at the feedback sample h = dt / sub (ZOH, eq. (2.2)
through :func:`geoauv.control.lqr.linear_models`), the command u = -K_k e(t_k - L) computed
from the error seen ``lag`` samples before the step and held for the step. The map of one
command step on (e_s, e_{s-1}, ..., e_{s-lag}) is linear; the loop is stable while its
spectral radius is below 1. The delay margin is the largest latency (a whole number of
samples) stable at every checked step; a flight whose latency exceeds ``MARGIN_SHARE`` of it
is refused. The latency predictor (``--predict``) is not counted on: the margin is the loop's
without it (on ``lauv-as-built`` the predictor halves the error but does not bring it within
the issue's 3 degrees, docs/control.md).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from geoauv.control.lqr import linear_models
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


def _radius(ad: Array, bd: Array, gain: Array, sub: int, lag: int) -> float:
    """Spectral radius of one command step of the frozen loop (error models ``ad``, ``bd``
    at the sample period, gain K (n, 12)) with the command from ``lag`` samples back."""
    blocks = lag + 1
    size = 12 * blocks
    history = np.eye(size)  # rows: e_s, e_{s-1}, ..., e_{s-lag} as functions of the start
    u = -gain @ history[12 * lag:12 * blocks]
    for _ in range(sub):
        new = ad @ history[:12] + bd @ u
        history = np.vstack((new, history[:-12]))
    return float(np.max(np.abs(np.linalg.eigvals(history))))


def learnt_gains(tracker, vehicle: Vehicle) -> Array:
    """The LQR gains as the disturbance observer leaves them on ``vehicle``: the rate part
    T K_delta e_delta scaled by 1 / (1 + max(c, 0)) per body axis, with c the responsiveness
    it learns there, (G_vehicle^-1)_aa / (G_model^-1)_aa - 1 (within EXCESS_RANGE; the axes
    it estimates); the designed gains without the observer."""
    gain = np.array(tracker.gain, dtype=float)
    observer = tracker.disturbance
    if observer is None:
        return gain
    low, high = EXCESS_RANGE
    c = np.diag(vehicle.metric_inverse) / np.diag(tracker.model.metric_inverse) - 1.0
    scale = 1.0 / (1.0 + np.maximum(np.clip(c, low, high) * observer.mask, 0.0))
    t = np.asarray(tracker.allocator.matrix, dtype=float)
    gain[:, :, 6:] = np.linalg.pinv(t) @ (scale[:, None] * t) @ gain[:, :, 6:]
    return gain


def delay_margin(tracker, vehicle: Vehicle, sub: int) -> float:
    """The largest latency (s, in samples of dt / sub) at which the tracker's LQR (with the
    disturbance observer's learnt scaling, :func:`learnt_gains`) keeps the frozen loop on
    ``vehicle`` stable at CHECKS steps of the plan; 0 when even no latency is stable."""
    h = tracker.dt / sub
    gain = learnt_gains(tracker, vehicle)
    steps = np.unique(np.linspace(0, tracker.steps - 1, CHECKS).astype(int))
    mid = tracker.t[steps] + 0.5 * tracker.dt
    plan = tracker.plan
    rotations = np.array([plan.pose(x)[:3, :3] for x in mid])
    twists = np.array([plan.body_velocity(x) for x in mid])
    ad, bd, _ = linear_models(vehicle, rotations, twists, h)

    def stable(lag: int) -> bool:
        return all(_radius(ad[j], bd[j], gain[k], sub, lag) < STABLE
                   for j, k in enumerate(steps))

    if not stable(0):
        return 0.0
    low, high = 0, max(1, int(round(MAX_LAG_S / h)))
    if stable(high):
        return high * h
    while high - low > 1:  # stable at low, not at high
        mid_lag = (low + high) // 2
        low, high = (mid_lag, high) if stable(mid_lag) else (low, mid_lag)
    return low * h


def check_latency(tracker, vehicle: Vehicle, latency_s: float, sub: int) -> float | None:
    """The delay margin (s) of an LQR flight with ``latency_s`` on ``vehicle``; an InputError
    naming the latency, the margin and the share kept when the latency is beyond
    MARGIN_SHARE of it. None for a flight without LQR or latency."""
    if tracker.gain is None or latency_s <= 0.0:
        return None
    margin = delay_margin(tracker, vehicle, sub)
    if latency_s > MARGIN_SHARE * margin + 1e-12:
        share = "" if MARGIN_SHARE == 1.0 else f"{MARGIN_SHARE:g} x "
        raise InputError(
            f"latency {latency_s:g} s: beyond {share}the delay margin "
            f"{margin:g} s of this plan's LQR on {vehicle.name} (the frozen loop at "
            f"{len(np.unique(np.linspace(0, tracker.steps - 1, CHECKS).astype(int)))} steps "
            f"of the plan); not flown")
    return margin
