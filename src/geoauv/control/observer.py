"""A time-varying Kalman filter on the tracking error, for LQR on onboard feedback (LQG).

The state is the error e = (eta, delta) of :mod:`geoauv.control.linearize`, and optionally
a slowly varying body acceleration d the model lacks. An extended Kalman filter: the
estimate is carried over a step by the nonlinear model under the thrust actually applied
(the linearisation alone misses the quadratic drag that damps a rotation the plan does not
have, and overpredicts), its covariance by the same discretised (Ad_k, Bd_k) the LQR uses --
except on the axes a gyro measures. There the attitude follows the gyro (strapdown): the
measured rate error is held over the step, not replaced by the model's, whose rotational
drag may be far from the vehicle's (the
identification's drags are a thousandth of the thesis's: a model that damps a yaw rate in
7 ms would otherwise swallow every heading error). It is corrected by the raw sensors, not
by an attitude computed from them:

* the accelerometer's direction of gravity k = -f / |f| (body axes), which is R^T e3 while
  the vehicle does not accelerate: k = R^T e3 moves by hat(k) psi for R exp(hat(psi)).
  Used only while |f| is within ``ACCEL_GATE`` of g (else the reading holds the vehicle's
  own acceleration, not only gravity);
* the depth error z - z_p = (R_p eta_translation)_3 to first order;
* the gyro rate(s) Omega_i - Omega_p,i = delta_Omega,i (yaw only with the HiTechnic gyro,
  three axes with ``imu3``; bias measured during the 1 s hold at the start).

Heading is not measured by anything onboard: the filter carries it by integrating its own
body rates through the kinematics (eta_dot = -ad(xi_p) eta + delta), so a yaw rate measured
while the vehicle is pitched or rolled counts as the body rate it is (integrating Omega_3 as
the heading rate, what the station's estimator does, is wrong by the pitch's cosine and the
roll's coupling). Surge, sway and their positions are not measured either: the filter
carries them by the model alone (dead reckoning, no sensor behind it) -- horizontal position
stays open loop.

With ``disturbance`` the filter also estimates d (6: m/s^2, rad/s^2), a random walk entering
the velocity error as delta_dot += d; the controller cancels what the thrusters can of it.
Noise levels (1 sigma): the sensor models of :mod:`geoauv.control.sensors`; process noise on
the accelerations (and on d) stands for the rest of the model error.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve

from geoauv import se3
from geoauv.vehicle import GRAVITY

Array = NDArray[np.float64]
GRAVITY_DIRECTION_SD = 0.01  # per component of k (about 0.6 deg): 1 count of 200 and the
# vehicle's own acceleration (a few mm/s^2) the reading also holds
ACCEL_GATE = 0.03  # |f| within 3 % of g: the reading is taken as gravity's direction
DEPTH_SD = 0.003  # m
RATE_SD = math.radians(0.3)  # rad/s, the gyro's white noise
BIAS_SD = math.radians(0.0005)  # rad/s, the calibration's residual (0.3 deg/s / sqrt(100))
BIAS_DRIFT_SD = math.radians(0.001)  # rad/s per sqrt(s)
LINEAR_ACCEL_SD = 0.02  # m/s^2 of model error, white
ANGULAR_ACCEL_SD = 0.3  # rad/s^2 of model error, white
MEASURED_ACCEL_SD = 10.0  # rad/s^2 on an axis the gyro measures: the gyro, not the model
LINEAR_DRIFT_SD = 0.02  # m/s^2 per sqrt(s): random walk of the unknown acceleration d
ANGULAR_DRIFT_SD = 2.0  # rad/s^2 per sqrt(s) (1 mm of CB offset is 1.6 rad/s^2 on roll)
ERROR = 12  # (eta, delta)


class ErrorObserver:
    """Predict with (Ad_k, Bd_k) and the applied du; correct with the onboard measurement."""

    def __init__(self, a_all: Array, b_all: Array, imu: str, dt: float,
                 disturbance: bool = False) -> None:
        """``imu``: "gyro1" (yaw rate only) or "imu3"; ``disturbance``: estimate d (else d
        stays 0)."""
        self.a_all, self.b_all = a_all, b_all
        self.rates = (0, 1, 2) if imu == "imu3" else (2,)
        self.dt = dt
        self.d = slice(ERROR, ERROR + 6)
        self.size = ERROR + 6
        self.x = np.zeros(self.size)
        self.p = np.diag([1e-6] * ERROR + [1e-6 * float(disturbance)] * 6)
        # an acceleration held over a step moves (eta, delta) by (dt^2/2, dt) to first order
        self.g = np.vstack((0.5 * dt * dt * np.eye(6), dt * np.eye(6)))
        accel = np.array([LINEAR_ACCEL_SD] * 3 + [ANGULAR_ACCEL_SD] * 3)
        accel[[3 + i for i in self.rates]] = MEASURED_ACCEL_SD
        drift = np.array([LINEAR_DRIFT_SD] * 3 + [ANGULAR_DRIFT_SD] * 3) * float(disturbance)
        self.w = np.zeros((self.size, self.size))
        self.w[:ERROR, :ERROR] = self.g @ np.diag(np.square(accel)) @ self.g.T
        self.w[self.d, self.d] = np.diag(np.square(drift) * dt)

    @property
    def disturbance(self) -> Array:
        """The estimated body acceleration d (m/s^2, rad/s^2) the model lacks."""
        return self.x[self.d]

    @property
    def error(self) -> Array:
        """The estimated tracking error e (12)."""
        return self.x[:ERROR]

    def predict(self, k: int, du: Array, prior: Array | None, plan_rate: Array) -> None:
        """From step k to k + 1 under the correction du (N) held over the step; ``prior`` is
        the error the nonlinear model reaches (None: the linear model's); ``plan_rate`` the
        plan's body rate Omega_p (rad/s) of the step. On a measured axis i the rate error is
        held and the attitude error integrates it (psi_dot = -Omega_p x psi + delta_Omega);
        how the rate changes over the step is left to the gyro's next reading
        (MEASURED_ACCEL_SD), not to the model."""
        a = np.eye(self.size)
        a[:ERROR, :ERROR], a[:ERROR, self.d] = self.a_all[k], self.g
        e0 = self.error.copy()
        e = self.a_all[k] @ e0 + self.b_all[k] @ du if prior is None else prior.copy()
        turn = -np.cross(plan_rate, e0[3:6]) * self.dt
        for i in self.rates:
            e[3 + i] = e0[3 + i] + turn[i] + self.dt * e0[9 + i]
            e[9 + i] = e0[9 + i]
            a[9 + i, :ERROR] = 0.0
            a[9 + i, 9 + i] = 1.0
            a[3 + i, :ERROR] = 0.0
            a[3 + i, 3:6] = -self.dt * se3.hat3(plan_rate)[i]
            a[3 + i, 3 + i] += 1.0
            a[3 + i, 9 + i] = self.dt
        self.x[:ERROR] = e + self.g @ self.x[self.d]
        self.p = a @ self.p @ a.T + self.w

    def correct(self, plan_pose: Array, plan_twist: Array, depth: float, rates: Array,
                force: Array) -> Array:
        """Update with the measured depth (m), gyro rates (rad/s, body axes, calibrated at
        the start) and accelerometer specific force f (m/s^2, body axes); return the error
        estimate e (12)."""
        rows, residual, sd = [], [], []
        norm = float(np.linalg.norm(force))
        if abs(norm - GRAVITY) <= ACCEL_GATE * GRAVITY:
            k_est = (plan_pose[:3, :3] @ se3.exp(np.r_[0, 0, 0, self.x[3:6]])[:3, :3])[2, :]
            c = np.zeros((3, self.size))
            c[:, 3:6] = se3.hat3(k_est)
            rows.append(c)
            residual.append(-np.asarray(force) / norm - k_est)
            sd += [GRAVITY_DIRECTION_SD] * 3
        c = np.zeros((1 + len(self.rates), self.size))
        c[0, :3] = plan_pose[2, :3]
        for row, axis in enumerate(self.rates, start=1):
            c[row, 9 + axis] = 1.0
        measured = np.r_[depth - plan_pose[2, 3],
                         [rates[i] - plan_twist[3 + i] for i in self.rates]]
        rows.append(c)
        residual.append(measured - c @ self.x)
        sd += [DEPTH_SD] + [RATE_SD] * len(self.rates)
        c, y = np.vstack(rows), np.concatenate(residual)
        s = c @ self.p @ c.T + np.diag(np.square(sd))
        gain = solve(s, c @ self.p, assume_a="pos").T
        self.x = self.x + gain @ y
        self.p = (np.eye(self.size) - gain @ c) @ self.p
        self.p = 0.5 * (self.p + self.p.T)
        return self.error
