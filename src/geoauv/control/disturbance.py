"""The disturbance observer of the LQR: the body acceleration the model lacks, estimated from
the velocity error and cancelled (docs/control.md, "Disturbance observer").

Over a command step j the error model of :mod:`geoauv.control.lqr` predicts
e_{j+1} = Ad_j e_j + Bd_j du_j. What the flown velocity error does beyond that prediction is
taken as a body acceleration d (m/s^2, rad/s^2) held over the step:

    r = delta_{j+1} - (Ad_j e_j + Bd_j du_j)_delta = G_j d,

with G_j the velocity block of the step's zero-order-hold response Gd_j to a unit
acceleration (:func:`geoauv.control.lqr.linear_models`). Each step the estimate moves toward
the raw G_j^-1 r by ``gain`` (1: the last step's value; smaller: a low-pass filter), on the axes a
sensor measures (all six with truth feedback, the gyro's with onboard feedback; the others
stay 0), and the controller applies the extra force -M d (what the thrusters can of it).

A plan's feedforward is computed on the model; on a vehicle whose drag, buoyancy, centre of
buoyancy or thrusters differ, the difference is such an acceleration, slowly varying along
the plan. The LQR alone holds it with a standing error of d / gain (6.4 deg of heading on
the route of docs/control.md with the identification's rotational drags); cancelled, it
leaves the error of the step it takes to see it. The prediction uses the design model
(:func:`geoauv.control.lqr.design_model`, no rotational drag): a vehicle can only damp more
than that, which the observer then sees as an acceleration opposing the rate error -- it
amplifies the command at most by the ratio of the model's step response to the vehicle's,
and the loop stays stable (a model that damps more than the vehicle would make the observer
overcorrect: docs/control.md).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
DEFAULT_GAIN = 1.0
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
    """d from the errors seen at consecutive steps and the corrections applied between."""

    def __init__(self, ad_all: Array, bd_all: Array, response_inverse: Array,
                 axes: tuple[int, ...], gain: float = DEFAULT_GAIN) -> None:
        """``ad_all``/``bd_all``: the discrete error models (:func:`geoauv.control.lqr.
        linear_models`); ``response_inverse``: :func:`velocity_response_inverse` of the
        same steps; ``axes``: the body axes estimated; ``gain`` in [0, 1] (0: off)."""
        self.ad_all, self.bd_all, self.response_inverse = ad_all, bd_all, response_inverse
        self.mask = np.zeros(6)
        self.mask[list(axes)] = 1.0
        self.gain = gain
        self.estimate = np.zeros(6)
        self._seen: tuple[int, Array] | None = None

    def update(self, k: int, e: Array, du: Array | None) -> Array:
        """Take the error e (12) seen at step k and the correction du (N) applied since the
        error seen at step k - 1 (None: unknown); return d (6, m/s^2 and rad/s^2). Steps
        missed (a slow link) or an unknown du leave d as it was."""
        seen, self._seen = self._seen, (k, np.array(e, dtype=float))
        if self.gain and seen is not None and seen[0] == k - 1 and du is not None:
            j, e_before = seen
            predicted = self.ad_all[j] @ e_before + self.bd_all[j] @ du
            raw = self.response_inverse[j] @ (e[6:] - predicted[6:])
            self.estimate = self.estimate + self.gain * (raw * self.mask - self.estimate)
        return self.estimate
