"""The disturbance observer of the LQR: the body acceleration the model lacks, estimated from
the velocity error and cancelled (docs/control.md, "Disturbance observer").

Over a command step j the error model of :mod:`geoauv.control.lqr` predicts
e_{j+1} = Ad_j e_j + Bd_j du_j + f_j, f_j the plan's own drift over the held step
(:func:`geoauv.control.flight.plan_drift`). What the flown velocity error does beyond that
prediction is taken as a body acceleration d (m/s^2, rad/s^2) held over the step:

    r = delta_{j+1} - (Ad_j e_j + Bd_j du_j + f_j)_delta = G_j d,

with G_j the velocity block of the step's zero-order-hold response Gd_j to a unit
acceleration (:func:`geoauv.control.lqr.linear_models`). Each step the estimate moves toward
the raw G_j^-1 r by ``gain`` (1: the last step's value; smaller: a low-pass filter), on the axes a
sensor measures (all six with truth feedback, the gyro's with onboard feedback; the others
stay 0), and the controller applies the extra force -M d (what the thrusters can of it).

A plan's feedforward is computed on the model; on a vehicle whose drag, buoyancy, centre of
buoyancy or thrusters differ, the difference is such an acceleration, slowly varying along
the plan. The LQR alone holds it with a standing error of d / gain (6.4 deg of heading on
the route of docs/control.md with the identification's rotational drags); cancelled, it
leaves the error of the step it takes to see it.

What the vehicle makes of the correction itself is not a disturbance: a vehicle that
answers (1 + c) times what the model predicts (the thesis's pitch inertia is ten times the
LAUV's: c = 9) shows c x in the residual, x the acceleration the model expected of du. An
observer that took it for d would cancel its own command, and with gain beta it diverges
once beta (1 + c) > 2 (make demo capsized). So c is estimated too, per axis, by least
squares on the step-to-step changes of the residual, in which a slowly varying d drops out
(:meth:`DisturbanceObserver.update`); d is the residual less c x, and the force that
cancels it is -M d / (1 + c). The LQR's rate feedback is scaled by 1 / (1 + c) too
(:attr:`DisturbanceObserver.scale`): its gains are designed on the model, and on a vehicle
that answers ten times as hard they make a bang-bang limit cycle. The prediction uses the
design model (:func:`geoauv.control.lqr.design_model`, no rotational drag).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from geoauv.options import DEFAULT_DISTURBANCE_GAIN as DEFAULT_GAIN
from geoauv.simulate_core import (  # the compiled loop's constants
    EXCESS_FORGETTING,
    EXCESS_PRIOR,
    EXCESS_RANGE,
    EXCESS_SPREAD_MAX,
)

Array = NDArray[np.float64]
TRUTH_AXES = (0, 1, 2, 3, 4, 5)  # body axes (surge, sway, heave, roll, pitch, yaw)


def velocity_response_inverse(gd_all: Array) -> Array:
    """G_j^-1 (N, 6, 6): the inverse of the velocity block of each step's response Gd_j
    (N, 12, 6) to a unit body acceleration held (:func:`geoauv.control.lqr.linear_models`)."""
    return np.linalg.inv(gd_all[..., 6:, :])


def interval_correction(corrections: Array, k: int, lag_steps: float) -> Array | None:
    """The thrust correction du (N) applied over the interval [t_{k-1} - L, t_k - L] between
    the feedback of steps k - 1 and k (L = ``lag_steps`` steps of latency): the step
    corrections ``corrections[j]`` (rows; NaN where no command was sent) weighted by their
    share of it; None when it reaches before the first step or over a step not sent."""
    m = math.floor(lag_steps + 1e-9)
    late = lag_steps - m if lag_steps - m > 1e-9 else 0.0
    j = k - 1 - m
    if j < 0 or (late and j < 1):
        return None
    du = (1.0 - late) * corrections[j] + (late * corrections[j - 1] if late else 0.0)
    return None if np.isnan(du).any() else du


class DisturbanceObserver:
    """d from the errors seen at consecutive steps and the corrections applied between, and
    the vehicle's responsiveness to those corrections (:meth:`update`)."""

    def __init__(self, ad_all: Array, bd_all: Array, response_inverse: Array,
                 axes: tuple[int, ...], gain: float = DEFAULT_GAIN,
                 drift: Array | None = None) -> None:
        """``ad_all``/``bd_all``: the discrete error models (:func:`geoauv.control.lqr.
        linear_models`); ``response_inverse``: :func:`velocity_response_inverse` of the
        same steps; ``axes``: the body axes estimated; ``gain`` in [0, 1] (0: off);
        ``drift``: :func:`geoauv.control.flight.plan_drift` of the steps (None: none)."""
        self.ad_all, self.bd_all, self.response_inverse = ad_all, bd_all, response_inverse
        self.drift = np.zeros((len(ad_all), 12)) if drift is None else drift
        self.mask = np.zeros(6)
        self.mask[list(axes)] = 1.0
        self.gain = gain
        self.estimate = np.zeros(6)  # d, m/s^2 and rad/s^2
        self.excess = np.zeros(6)  # c: the vehicle gives (1 + c) x the model's response
        self.spread = np.full(6, EXCESS_PRIOR)  # the least-squares variance of c
        self._seen: tuple[int, Array] | None = None
        self._before: tuple[Array, Array] | None = None  # (raw d, x) of the step before

    @property
    def scale(self) -> Array:
        """1 / (1 + max(c, 0)) per body axis: the share of the LQR's rate feedback
        (T K_delta delta) to apply on a vehicle that answers (1 + c) times what the model
        predicts -- the part that acts within a step, where inertia rules; the pose feedback
        stays whole (at rest the restoring stiffness, not the inertia, sets what it holds:
        scaling it too left the as-built vehicle 2.3 deg off its goals). Never more than 1:
        a vehicle that answers less (c < 0: one with the rotational drag the design leaves
        out, which the LQR holds as designed) gets the designed force."""
        return 1.0 / (1.0 + np.maximum(self.excess, 0.0))

    @property
    def cancel(self) -> Array:
        """d / (1 + c) (6, m/s^2 and rad/s^2): the acceleration whose force -M d / (1 + c)
        gives the vehicle -d."""
        return self.estimate / (1.0 + self.excess)

    def update(self, k: int, e: Array, du: Array | None) -> Array:
        """Take the error e (12) seen at step k and the correction du (N) applied since the
        error seen at step k - 1 (None: unknown); return the acceleration to cancel,
        :attr:`cancel`.

        Per axis, the raw acceleration r = G^-1 (delta_k - prediction) holds the unknown d
        and what the vehicle made of du beyond the model, c x with x = G^-1 (Bd du)_delta:
        r = d + c x. A model that is too heavy (the thesis's pitch inertia is ten times the
        LAUV's) would make an observer that takes all of r for d cancel its own command
        and oscillate (a gain beyond 2 / (1 + c) diverges). c is found by least squares on
        the changes from step to step, where the slowly varying d drops out:
        r_k - r_{k-1} = c (x_k - x_{k-1}) (forgetting factor ``EXCESS_FORGETTING``),
        within ``EXCESS_RANGE``; then d moves toward r - c x. Steps missed (a slow link) or
        an unknown du leave both as they were."""
        seen, self._seen = self._seen, (k, np.array(e, dtype=float))
        if not (self.gain and seen is not None and seen[0] == k - 1 and du is not None):
            self._before = None
            return self.cancel
        j, e_before = seen
        predicted = self.ad_all[j] @ e_before + self.bd_all[j] @ du + self.drift[j]
        raw = self.response_inverse[j] @ (e[6:] - predicted[6:])
        x = self.response_inverse[j] @ (self.bd_all[j] @ du)[6:]
        if self._before is not None:
            y, phi = raw - self._before[0], x - self._before[1]
            p, c = self.spread, self.excess
            den = EXCESS_FORGETTING + phi * phi * p
            c = c + p * phi * (y - c * phi) / den
            self.spread = np.minimum((p - p * p * phi * phi / den) / EXCESS_FORGETTING,
                                     EXCESS_SPREAD_MAX)
            self.excess = np.clip(c, *EXCESS_RANGE) * self.mask
        self._before = (raw, x)
        self.estimate = self.estimate + self.gain * (
            (raw - self.excess * x) * self.mask - self.estimate)
        return self.cancel
