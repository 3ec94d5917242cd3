"""A time-varying Kalman filter on the tracking error, for LQR on onboard feedback (LQG).

The state is the error e = (eta, delta) of :mod:`geoauv.control.linearize`. An extended
Kalman filter: the
estimate is carried over a step by the nonlinear model under the thrust actually applied
(the linearisation alone misses the quadratic drag that damps a rotation the plan does not
have, and overpredicts), its covariance by the same discretised (Ad_k, Bd_k) the LQR uses --
except on the axes a gyro measures. There the attitude follows the gyro (strapdown): the
measured rate error is held over the step, not replaced by the model's, whose rotational
drag may be far from the vehicle's (the
identification's drags are a thousandth of the thesis's: a model that damps a yaw rate in
7 ms would otherwise swallow every heading error). It is corrected by the raw sensors, not
by an attitude computed from them:

* the accelerometer's direction of gravity: the specific force f = a - g R^T e3 (body axes)
  less the vehicle's own acceleration a = nu_dot + Omega x nu that the model expects under
  the thrust applied (:func:`own_acceleration`), normalised: k = -(f - a) / |f - a|, which
  is R^T e3, and k moves by hat(k) psi for R exp(hat(psi)). Without that subtraction a
  surge that switches from accelerating to braking (0.1 m/s^2 in a step on the planner's
  routes) reads as a pitch of 0.6 deg, the filter takes it for a pitch rate, and the LQR
  answers it with a real one (3.5 deg on the route of docs/control.md). Used only while
  |f - a| is within ``ACCEL_GATE`` of g (else the reading holds more of the vehicle's own
  acceleration than the model explains);
* the depth error z - z_p = (R_p eta_translation)_3 to first order;
* the gyro rate(s) Omega_i - Omega_p,i = delta_Omega,i (yaw only with the HiTechnic gyro,
  three axes with ``imu3``; bias measured during the hold at the start,
  :data:`geoauv.sensing.onboard.CALIBRATION_S`).

Heading is not measured by anything onboard: the filter carries it by integrating its own
body rates through the kinematics (eta_dot = -ad(xi_p) eta + delta), so a yaw rate measured
while the vehicle is pitched or rolled counts as the body rate it is (integrating Omega_3 as
the heading rate, what the station's estimator does, is wrong by the pitch's cosine and the
roll's coupling). Surge, sway and their positions are not measured either: the filter
carries them by the model alone (dead reckoning, no sensor behind it) -- horizontal position
stays open loop.

Noise levels (1 sigma): the sensor models of :mod:`geoauv.sensing.onboard`; process noise on
the accelerations stands for the rest of the model error. The acceleration the model lacks
is estimated outside the filter, on the gyro's axes only
(:mod:`geoauv.control.disturbance`): a filter state for it on axes nothing measures let
the estimate and the controller chase each other (a capsize on the benchmark).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from geoauv.core import kalman, laws
from geoauv.core.kalman import ACCEL_GATE, ERROR  # noqa: F401 (the gate is documented here)
from geoauv.core.rigid_body import of_vehicle
from geoauv.sensing.models import COUNTS_PER_G, SensorModel
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]
GRAVITY_DIRECTION_SD = 0.0025  # per component of k (about 0.15 deg): half the
# accelerometer's noise of 1 count of 200 (the vehicle's own acceleration is subtracted:
# own_acceleration). The filter leans on the reading more than its noise alone would say,
# because the model it weighs the reading against may have 1000x the vehicle's rotational
# drag: on the benchmark, 0.005 left mission 3 with buoyancy + 1 % at 3.27 deg, 0.0025 at
# 2.75 deg (docs/control.md, "What the controller sees")
DEPTH_SD = 0.003  # m
RATE_SD = math.radians(0.3)  # rad/s, the gyro's white noise
LINEAR_ACCEL_SD = 0.02  # m/s^2 of model error, white
ANGULAR_ACCEL_SD = 0.3  # rad/s^2 of model error, white
MEASURED_ACCEL_SD = 10.0  # rad/s^2 on an axis the gyro measures: the gyro, not the model
EXCESS_PRIOR = (laws.EXCESS_PRIOR, laws.DRAG_SCALE_START[1])  # the variances of a learnt
# responsiveness c and drag share s at the start (the disturbance observer's on the rotation
# axes it learns, where its s = (1 + c) times this one's starts at 1 too)
LEARNT_DRAG_SHARE = laws.DRAG_SCALE_START[0]  # s at the start (c starts at 0, the model's):
# none of the model's
# rotational drag, which the LQR and the filter's covariance already do not count on
# (geoauv.control.lqr.DESIGN_ROTATIONAL_DRAG) and the filter no longer damps the error's
# rate by (kalman.responses); s is learnt from the plan's own rates only, so from 0 the route
# met its first pitch ramp, 36 s in, believing the thesis's drag and overshot it by 3.2-3.5
# deg at 50 ms (docs/control.md)
LEARNT_AXES = np.array([1.0, 1.0, 0.0])  # the rotation axes whose c and s the filter learns
# when no gyro measures them: roll and pitch (roll since its regressors come from the
# model's flight without rotational drag, kalman.responses; before that, learning roll
# cost 7-8 deg of roll on lauv-as-built's missions 1 and 3 at 30 ms; docs/control.md)
EXCESS_WALK = 1e-4  # the variance a step adds to c (its random walk: sd 0.1 over 100 steps)
# The filter that learns c and s reads the tilt with the accelerometer's own noise, one
# count and its rounding (1/sqrt(12) count) per component of k, about 0.0052, not
# GRAVITY_DIRECTION_SD's half of it, and takes a smaller white model error on the axes it
# learns: with the loop's noise understated, c soaked up the correlation between the commands
# and the filter's own errors (docs/control.md, "Why the learnt c moves")
LEARNING_GRAVITY_DIRECTION_SD = math.hypot(SensorModel.accel_noise, math.sqrt(1.0 / 12.0)) \
    / COUNTS_PER_G
LEARNT_ACCEL_SD = 0.1  # rad/s^2 of model error, white, on the axes whose c and s are learnt


def own_acceleration(model: Vehicle, matrix: Array, thrust: Array, pose: Array,
                     twist: Array) -> Array:
    """a = nu_dot + Omega x nu (body axes, m/s^2): the acceleration of the vehicle's centre of
    gravity that the model (thruster matrix ``matrix``) gives at ``pose`` (4x4) and body
    ``twist`` under the thrusters' forces ``thrust`` (N), eq. (2.2); an accelerometer there
    reads f = a - g R^T e3 (:func:`geoauv.core.kalman.own_acceleration`)."""
    out = np.empty(3)
    kalman.own_acceleration(of_vehicle(model), np.ascontiguousarray(matrix, dtype=float),
                            np.ascontiguousarray(thrust, dtype=float),
                            np.ascontiguousarray(pose, dtype=float),
                            np.ascontiguousarray(twist, dtype=float), out)
    return out


def filter_models(a_all: Array, b_all: Array, imu: str, dt: float,
                  learn: bool = False) -> kalman.Kalman:
    """The filter's models for the kernels: the error models (Ad_k, Bd_k), the gyro's axes
    ("gyro1": yaw, "imu3": all three), and the process noise W = G diag(sd^2) G^T of an
    acceleration held over a step, G = (dt^2/2 I, dt I); with ``learn`` the LEARNT_AXES no
    gyro measures learn their responsiveness c and drag share s
    (:func:`geoauv.core.kalman.predict`), with the sensors' own tilt noise and
    LEARNT_ACCEL_SD on those axes."""
    rates = (0, 1, 2) if imu == "imu3" else (2,)
    g = np.vstack((0.5 * dt * dt * np.eye(6), dt * np.eye(6)))
    accel = np.array([LINEAR_ACCEL_SD] * 3 + [ANGULAR_ACCEL_SD] * 3)
    accel[[3 + i for i in rates]] = MEASURED_ACCEL_SD
    mask = np.zeros(3)
    mask[list(rates)] = 1.0
    learnt = (1.0 - mask) * LEARNT_AXES * float(learn)
    accel[3:][learnt > 0.0] = LEARNT_ACCEL_SD
    tilt = LEARNING_GRAVITY_DIRECTION_SD if learnt.any() else GRAVITY_DIRECTION_SD
    return kalman.Kalman(np.ascontiguousarray(a_all, dtype=float),
                         np.ascontiguousarray(b_all, dtype=float),
                         tuple(float(v) for v in mask), float(dt),
                         g @ np.diag(np.square(accel)) @ g.T,
                         (float(tilt), float(DEPTH_SD), float(RATE_SD)), learnt,
                         EXCESS_WALK)


def learning_state(learn: Array) -> kalman.KalmanState:
    """The filter's state at the start: no error, and on the rotation axes ``learn`` (3,
    1.0 where learnt) c = 0 and s = LEARNT_DRAG_SHARE with the variances EXCESS_PRIOR."""
    return kalman.kalman_state(learn, EXCESS_PRIOR, LEARNT_DRAG_SHARE)


class ErrorObserver:
    """Predict with (Ad_k, Bd_k) and the applied du; correct with the onboard measurement
    (:mod:`geoauv.core.kalman`)."""

    def __init__(self, a_all: Array, b_all: Array, imu: str, dt: float,
                 learn: bool = False) -> None:
        """``imu``: "gyro1" (yaw rate only) or "imu3"; ``learn``: the responsiveness of the
        axes no gyro measures is learnt (:func:`filter_models`)."""
        self.models = filter_models(a_all, b_all, imu, dt, learn)
        self.rates = tuple(int(i) for i in np.flatnonzero(self.models.rates))
        self.dt = dt
        self.state = learning_state(self.models.learn)

    @property
    def error(self) -> Array:
        """The estimated tracking error e (12)."""
        return self.state.x

    def predict(self, k: int, du: Array, prior: Array | None, plan_rate: Array,
                drive: Array | None = None, dragging: Array | None = None,
                damping: Array | None = None) -> None:
        """From step k to k + 1 under the correction du (N) held over the step; ``prior`` is
        the error the nonlinear model reaches (None: the linear model's); ``plan_rate`` the
        plan's body rate Omega_p (rad/s) of the step; ``drive`` the rate change the model
        gives without its rotational drag, ``dragging`` the rate its drag takes off the
        plan's rates and ``damping`` off the error's (3 each, rad/s,
        :func:`geoauv.core.kalman.responses`; None: 0), for the axes whose
        responsiveness is learnt. On a measured axis
        i the rate error is held and the attitude error integrates it (psi_dot = -Omega_p x
        psi + delta_Omega); how the rate changes over the step is left to the gyro's next
        reading
        (MEASURED_ACCEL_SD), not to the model."""
        kalman.predict(self.models, self.state, int(k), np.ascontiguousarray(du, dtype=float),
                       np.zeros(ERROR) if prior is None else np.ascontiguousarray(prior, float),
                       prior is not None, np.ascontiguousarray(plan_rate, dtype=float),
                       tuple(np.zeros(3) if r is None else np.ascontiguousarray(r, float)
                             for r in (drive, dragging, damping)))

    def correct(self, plan_pose: Array, plan_twist: Array, depth: float, rates: Array,
                force: Array, acceleration: Array | None = None) -> Array:
        """Update with the measured depth (m), gyro rates (rad/s, body axes, calibrated at
        the start) and accelerometer specific force f (m/s^2, body axes), less the
        ``acceleration`` a the model expects of the vehicle (:func:`own_acceleration`;
        None: 0); return the error estimate e (12)."""
        kalman.correct(self.models, self.state, np.ascontiguousarray(plan_pose, dtype=float),
                       np.ascontiguousarray(plan_twist, dtype=float), float(depth),
                       np.ascontiguousarray(rates, dtype=float),
                       np.ascontiguousarray(force, dtype=float),
                       np.zeros(3) if acceleration is None
                       else np.ascontiguousarray(acceleration, dtype=float))
        return self.error
