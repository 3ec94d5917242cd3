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
cancels it is -M d / (1 + c) once c is sure; while it is learnt, -M d (1 + c) / ((1 + c)^2
+ V) with V the variance of c (:func:`geoauv.core.laws.excess_doubt`): the same residual
that has not yet taught c shows the cancel's own answer, and a certain cancel on a c
learnt from 0 where the vehicle has 8.88 diverged (:func:`geoauv.core.laws.lqr_force`).
The LQR's rate feedback is scaled by 1 / sqrt(1 + c) too
(:attr:`DisturbanceObserver.scale`): its gains are designed on the model, and on a vehicle
that answers ten times as hard they make a bang-bang limit cycle. The prediction uses the
design model (:func:`geoauv.control.lqr.design_model`, no rotational drag).

A plan's feedforward carries the model's rotational drag; on a vehicle with a thousandth of
it (the as-built LAUV) that torque accelerates instead of balancing, and at a turn's start,
stop or reversal it changes faster than d can follow. So the residual is r = d + c x + s a,
a the feedforward's rotational-drag acceleration (M^-1 of sigma less sigma without
rotational drag, per step), s its scale on the vehicle ((1 + c)(1 - D_vehicle / D_model)),
learnt with c by the same least squares (not forgotten: a constant of the vehicle), and the
command cancels s a_k of its own step with d (docs/control.md, "Learning the feedforward's
rotational drag"). On a rotation axis s starts at 1 with variance 1, the Kalman filter's
start (none of the model's rotational drag: :data:`geoauv.core.laws.DRAG_SCALE_START`); from
0 with c's variance 10 a turn's first steps, which change x and a together, threw c to -0.9
(docs/control.md, "The drag share starts as the filter's").

Behind a link's latency L the errors of steps k - 1 and k were seen at t_{k-1} - L and
t_k - L, and du is the correction over that interval (:func:`interval_correction`); with
jitter, its expectation over the commands' random arrival -- taking the commands as on time
biased c (on the as-built LAUV, c = 8.88 in pitch, it learnt 6.2 / 11.3 / 6.3 at 0 / 30 /
50 ms with 20 ms of jitter; docs/control.md, "Latency").
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from geoauv.core import laws
from geoauv.core.laws import Disturbance, disturbance_state
from geoauv.options import DEFAULT_DISTURBANCE_GAIN as DEFAULT_GAIN

Array = NDArray[np.float64]
TRUTH_AXES = (0, 1, 2, 3, 4, 5)  # body axes (surge, sway, heave, roll, pitch, yaw)


def velocity_response_inverse(gd_all: Array) -> Array:
    """G_j^-1 (N, 6, 6): the inverse of the velocity block of each step's response Gd_j
    (N, 12, 6) to a unit body acceleration held (:func:`geoauv.control.lqr.linear_models`)."""
    return np.linalg.inv(gd_all[..., 6:, :])


def interval_correction(corrections: Array, k: int, lag_steps: float,
                        jitter_steps: float = 0.0) -> Array | None:
    """The thrust correction du (N) applied over the interval [t_{k-1} - L, t_k - L] between
    the feedback of steps k - 1 and k (L = ``lag_steps`` steps of latency): the step
    corrections ``corrections[j]`` (rows; NaN where no command was sent) weighted by their
    share of it -- its expectation when each command arrives a uniform [0, J) late (J =
    ``jitter_steps`` steps, at most one; :func:`geoauv.core.laws.expected_correction`);
    None when it reaches before the first step or over a step not sent."""
    rows = np.ascontiguousarray(corrections, dtype=float)
    du = np.empty(rows.shape[1])
    known = laws.expected_correction(rows, int(k), float(lag_steps), float(jitter_steps), du)
    return du if known else None


class DisturbanceObserver:
    """d from the errors seen at consecutive steps and the corrections applied between, and
    the vehicle's responsiveness to those corrections (:meth:`update`, by
    :func:`geoauv.core.laws.observe`)."""

    def __init__(self, error_models: tuple[Array, Array], response_inverse: Array,
                 axes: tuple[int, ...], gain: float = DEFAULT_GAIN,
                 drift: Array | None = None, given: Array | None = None,
                 dragging: Array | None = None, jitter_steps: float = 0.0) -> None:
        """``error_models``: the discrete error models (Ad, Bd) of every step
        (:func:`geoauv.control.lqr.linear_models`); ``response_inverse``:
        :func:`velocity_response_inverse` of the same steps; ``axes``: the body axes
        estimated; ``gain`` in [0, 1] (0: off);
        ``drift``: :func:`geoauv.control.flight.plan_drift` of the steps (None: none);
        ``given``: the responsiveness c (6) kept on the axes not estimated (None: 0);
        ``dragging``: (N, 6), the model's acceleration of the rotational drag in each step's
        feedforward, whose scale s the observer learns (None: zeros, s stays 0);
        ``jitter_steps``: the largest lateness of a command's arrival, in steps (the
        correction each step is compared with is its expectation over it)."""
        ad_all, bd_all = error_models
        mask = np.zeros(6)
        mask[list(axes)] = 1.0
        self.given = (None if given is None
                      else np.where(mask > 0.0, 0.0, np.asarray(given, dtype=float)))
        drift = np.zeros((len(ad_all), 12)) if drift is None else drift
        dragging = np.zeros((len(ad_all), 6)) if dragging is None else dragging
        self.models = Disturbance(*(np.ascontiguousarray(m, dtype=float) for m in
                                    (ad_all, bd_all, response_inverse, drift, mask)),
                                  float(gain), np.ascontiguousarray(dragging, dtype=float),
                                  float(jitter_steps))
        self.state = disturbance_state(self.given, mask)

    @property
    def mask(self) -> Array:
        """1 on the body axes estimated, 0 elsewhere."""
        return self.models.mask

    @property
    def estimate(self) -> Array:
        """d (6), m/s^2 and rad/s^2."""
        return self.state.estimate

    @property
    def excess(self) -> Array:
        """c (6): the vehicle gives (1 + c) x the model's response."""
        return self.state.excess

    @property
    def scale(self) -> Array:
        """1 / sqrt(1 + max(c, 0)) per body axis: the share of the LQR's rate feedback
        (T K_delta delta) to apply on a vehicle that answers (1 + c) times what the model
        predicts -- the part that acts within a step, where inertia rules; the pose feedback
        stays whole (at rest the restoring stiffness, not the inertia, sets what it holds:
        scaling it too left the as-built vehicle 2.3 deg off its goals). With the pose gain
        k_p whole and the inertia J / (1 + c), the damping ratio k_d / (2 sqrt(k_p J)) of an
        axis is the design's when k_d is scaled by 1 / sqrt(1 + c) (1 / (1 + c), the
        scaling of issue 28's first sessions, left it sqrt(1 + c) = 3.3 times smaller in
        pitch on the as-built LAUV: the route's heave, whose Munk moment destabilises
        pitch, had a frozen loop unstable without latency). Never more than 1: a vehicle
        that answers less (c < 0: one with the rotational drag the design leaves out, which
        the LQR holds as designed) gets the designed force."""
        return 1.0 / np.sqrt(1.0 + np.maximum(self.excess, 0.0))

    @property
    def drag_scale(self) -> Array:
        """s (6): the vehicle shows s a beyond the model, a the feedforward's rotational-drag
        acceleration (``dragging``)."""
        return self.state.drag_scale

    @property
    def cancel(self) -> Array:
        """d (1 + c) / ((1 + c)^2 + V) + s a_k / (1 + c) (6, m/s^2 and rad/s^2), a_k the
        rotational-drag acceleration of the last step observed, V the variance of c
        (:func:`geoauv.core.laws.excess_doubt`): the acceleration whose force -M times it
        gives the vehicle -(d + s a_k) when c is sure (V = 0), less of d while it is not
        (:func:`geoauv.core.laws.cancelled`, the kernel :func:`geoauv.core.laws.lqr_force`
        adds)."""
        return laws.cancelled(self.state)

    def update(self, k: int, e: Array, du: Array | None, lag_steps: float = 0.0) -> Array:
        """Take the error e (12) seen at step k, ``lag_steps`` late, and the correction du
        (N) applied since the error seen at step k - 1 (None: unknown); return the
        acceleration to cancel, :attr:`cancel`. The feedforward's drag acceleration is
        weighted over the same interval as du (:func:`geoauv.core.laws.observe`).

        Per axis, the raw acceleration r = G^-1 (delta_k - prediction) holds the unknown d
        and what the vehicle made of du beyond the model, c x with x = G^-1 (Bd du)_delta:
        r = d + c x. A model that is too heavy (the thesis's pitch inertia is ten times the
        LAUV's) would make an observer that takes all of r for d cancel its own command
        and oscillate (a gain beyond 2 / (1 + c) diverges). c is found by least squares on
        the changes from step to step, where the slowly varying d drops out:
        r_k - r_{k-1} = c (x_k - x_{k-1}) (forgetting factor ``EXCESS_FORGETTING``),
        within ``EXCESS_RANGE``; then d moves toward r - c x. Steps missed (a slow link) or
        an unknown du leave both as they were."""
        known = du is not None
        du = np.zeros(self.models.bd.shape[2]) if du is None else du
        laws.observe(self.models, self.state, int(k), np.ascontiguousarray(e, dtype=float),
                     np.ascontiguousarray(du, dtype=float), known, float(lag_steps))
        return self.cancel
