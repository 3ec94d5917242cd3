"""What the LAUV itself can measure, and the estimate the controller gets from it.

Sensors (body axes x fore, y starboard, z keel), sampled at the telemetry rate (100 Hz) with
the errors of :class:`geoauv.station.virtual.SensorModel`:

* the HiTechnic gyro (NGY1044): yaw rate Omega_3 in deg/s, with bias and white noise, sent in
  0.1 deg/s (``gyro1``, as in the thesis); ``imu3`` is a three-axis gyro with the same errors;
* the HiTechnic accelerometer (NAC1040): specific force f = nu_dot + Omega x nu - g R^T e3 in
  counts (200 = 1 g), clipped at +-2 g, whole counts;
* the depth sensor, a TE MS5837-30BA (Blue Robotics Bar30) on the NXT's I2C port: absolute
  pressure p_surface + rho g z, 0-30 bar, 0.2 mbar (20 Pa = 2 mm of water) resolution,
  10 Pa noise.

``gyro1`` goes through the station's :class:`~geoauv.station.estimator.Estimator` (tilt by
atan2 of the accelerometer, yaw by the integrated gyro, depth from pressure), exactly what
``mission fly`` sees; ``imu3`` through a complementary (Mahony) filter on SO(3) with the
accelerometer's gravity direction. Nothing onboard measures horizontal position or velocity:
the estimate takes them from the plan (they stay open loop).

The errors of one flight's sensors (:class:`SensorErrors`: noise, and biases added to the
exact reading before noise and quantisation) are the truth vehicle's own: a vehicle file's
optional ``[sensors]`` table (:func:`sensor_errors`), sampled by ``geoauv robust``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from geoauv import se3
from geoauv.options import IMUS  # noqa: F401 (re-exported: the choices)
from geoauv.station import protocol as p
from geoauv.station.estimator import Estimator
from geoauv.station.virtual import COUNTS_PER_G, TELEMETRY_HZ, SensorModel, specific_force
from geoauv.vehicle import GRAVITY

Array = NDArray[np.float64]
CALIBRATION_S = 5.0  # held still at the start while the gyro bias is measured (1 s left the
# bias 0.03 deg/s off, 1 sigma: 2 deg of heading over mission 3; docs/control.md)
RATE_FILTER_S = 0.2  # time constant of the differentiated tilt and depth (s)
MAHONY_GAIN = 2.0  # 1/s, pull of the accelerometer's gravity direction on the attitude


def specific_force_reading(counts) -> Array:
    """The accelerometer's counts (200 = 1 g, body axes) as a specific force (m/s^2)."""
    return np.asarray(counts, dtype=float) * GRAVITY / COUNTS_PER_G


@dataclass(frozen=True)
class SensorErrors:
    """The onboard sensors' errors (1 sigma of the white noise, constant biases) of one
    flight; defaults: :class:`~geoauv.station.virtual.SensorModel`'s, no bias. The gyro bias
    is measured while the vehicle is held still at the start and subtracted (a constant bias
    leaves only its 0.1 deg/s rounding); the accelerometer's (counts, 200 = 1 g, body axes)
    tilts the attitude; the depth sensor's (Pa) offsets the depth by bias / (rho g)."""

    gyro_bias_deg_s: float = SensorModel.gyro_bias
    gyro_noise_deg_s: float = SensorModel.gyro_noise
    accel_noise_counts: float = SensorModel.accel_noise
    accel_bias_counts: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pressure_noise_pa: float = SensorModel.pressure_noise_pa
    pressure_bias_pa: float = 0.0

    FIELDS = ("gyro_bias_deg_s", "gyro_noise_deg_s", "accel_noise_counts",
              "pressure_noise_pa", "pressure_bias_pa")

    def model(self, rng: np.random.Generator) -> SensorModel:
        """The sensor model with these noise levels (biases: :class:`OnboardSensors`)."""
        return SensorModel(gyro_bias=self.gyro_bias_deg_s, gyro_noise=self.gyro_noise_deg_s,
                           accel_noise=self.accel_noise_counts,
                           pressure_noise_pa=self.pressure_noise_pa, rng=rng)

    def document(self) -> dict:
        """The ``[sensors]`` table of a vehicle file as plain data (geoauv.tomlwrite)."""
        return {**{name: float(getattr(self, name)) for name in self.FIELDS},
                "accel_bias_counts": [float(v) for v in self.accel_bias_counts]}


def sensor_errors(path: str | Path | None) -> SensorErrors:
    """The ``[sensors]`` table of a vehicle file (the defaults without one, or without a
    file); one InputError line per mistake."""
    from geoauv.errors import InputError
    from geoauv.tomlread import Reader, read_toml
    from geoauv.vehicle import resolve_vehicle_path

    if path is None:
        return SensorErrors()
    file = resolve_vehicle_path(path)
    top = Reader(read_toml(file, InputError), str(file), error=InputError)
    if not top.has("sensors"):
        return SensorErrors()
    table = top.table("sensors")
    values = {name: table.number(name, "", nonneg="noise" in name,
                                 default=getattr(SensorErrors, name))
              for name in SensorErrors.FIELDS}
    bias = (table.vector("accel_bias_counts", 3, "counts") if table.has("accel_bias_counts")
            else SensorErrors.accel_bias_counts)
    table.finish()
    return SensorErrors(**values, accel_bias_counts=tuple(bias))


class TiltRates:
    """Body rates from the measured attitude, and the depth rate: first-order filtered
    derivatives (time constant RATE_FILTER_S) of the zyx Euler angles, mapped to body rates
    Omega = E(euler)^-1 euler_dot, and of the depth (m/s, down). Only roll and pitch rates
    are meaningful from an accelerometer tilt (its yaw is the integrated gyro)."""

    def __init__(self) -> None:
        self.euler_rate = np.zeros(3)
        self.omega = np.zeros(3)  # rad/s, body axes
        self.depth_rate = 0.0
        self._last: tuple[float, Array, float] | None = None

    def update(self, t: float, rot: Array, depth: float) -> None:
        """Take the attitude R (body to inertial) and depth (m) measured at time t (s)."""
        euler = se3.matrix_to_euler(rot)
        if self._last is not None and t > self._last[0]:
            dt = t - self._last[0]
            blend = dt / (RATE_FILTER_S + dt)
            diff = (euler - self._last[1] + np.pi) % (2 * np.pi) - np.pi
            self.euler_rate += blend * (diff / dt - self.euler_rate)
            self.depth_rate += blend * ((depth - self._last[2]) / dt - self.depth_rate)
            self.omega = np.linalg.solve(se3.euler_rate_matrix(euler), self.euler_rate)
        self._last = (t, euler, depth)


class OnboardSensors:
    """Sensor readings of a true state and the estimate built from them, one sample at a time.

    ``update(t, state, nu_dot)`` reads the sensors at time t (s); ``estimate(plan_pose,
    plan_twist)`` is the pose and body twist the controller sees: attitude, angular rates and
    depth (and its rate) from the sensors, horizontal position and velocity from the plan.
    """

    def __init__(self, imu: str, model: SensorModel, start_yaw: float,
                 errors: SensorErrors | None = None) -> None:
        self.imu, self.model = imu, model
        errors = errors or SensorErrors()
        self.accel_bias = np.array(errors.accel_bias_counts) * GRAVITY / COUNTS_PER_G  # m/s^2
        self.depth_bias = errors.pressure_bias_pa / (model.water_density * GRAVITY)  # m
        self.estimator = Estimator(calibration_samples=int(CALIBRATION_S * TELEMETRY_HZ),
                                   surface_pa=model.surface_pa, density=model.water_density)
        self.start_yaw = start_yaw
        self.rot = np.eye(3)
        self.omega = np.zeros(3)
        self.gyro = np.zeros(3)  # bias-corrected gyro rates (rad/s); gyro1: only [2] exists
        self.bias3 = np.zeros(3)
        self.force = np.zeros(3)  # the accelerometer's specific force (m/s^2, body axes)
        self._still: list[Array] = []
        self.depth = 0.0
        self.rates = TiltRates()
        self._t_last: float | None = None

    @property
    def calibrated(self) -> bool:
        return self.estimator.calibrated

    def read(self, t: float, state: Array, nu_dot: Array) -> tuple[p.Telemetry, Array]:
        """Telemetry (as the vehicle sends it) and the three gyro rates (deg/s) at state."""
        s = self.model
        rates = np.degrees(state[10:13]) + s.gyro_bias + s.gyro_noise * s.rng.standard_normal(3)
        accel = s.accel_counts(specific_force(state, nu_dot) + self.accel_bias)
        pressure = s.pressure_pa(float(state[2]) + self.depth_bias)
        telemetry = p.Telemetry(gyro_deg_s=round(float(rates[2]), 1), accel=accel, battery_mv=0,
                                vehicle_ms=int(round(t * 1000)) & 0xFFFFFFFF, echo_ms=0,
                                powers=(0,) * p.MOTORS, maneuver=0, watchdog=False,
                                pressure_pa=pressure)
        return telemetry, np.round(rates, 1)

    def update(self, t: float, state: Array, nu_dot: Array) -> None:
        """Read the sensors at the true state (r, q, xi) and its nu_dot; update the estimate."""
        telemetry, rates = self.read(t, state, nu_dot)
        was_calibrated = self.calibrated
        o = self.estimator.update(telemetry)
        if not was_calibrated:
            self._still.append(rates)
            if self.calibrated:  # the flight begins: heading from the plan, as mission fly
                self.estimator.yaw = math.degrees(self.start_yaw) % 360.0
                self.bias3 = np.mean(self._still, axis=0)
                self.rot = se3.euler_to_matrix([math.radians(o.roll), math.radians(o.pitch),
                                                self.start_yaw])
        self.gyro = np.radians(rates - self.bias3)
        self.force = specific_force_reading(telemetry.accel)
        if self.imu == "gyro1":
            self.gyro[2] = math.radians(telemetry.gyro_deg_s - o.gyro_bias)
        if o.depth is not None:  # None: pressure outside the sensor's range, keep the last
            self.depth = o.depth
        if self.imu == "imu3":
            self._mahony(t, np.radians(rates - self.bias3), np.array(telemetry.accel, float))
        else:
            euler = np.radians((o.roll, o.pitch, o.yaw))
            self.rot = se3.euler_to_matrix(euler)
            self.omega[2] = math.radians(telemetry.gyro_deg_s - o.gyro_bias)
        self.rates.update(t, self.rot, self.depth)
        if self.imu == "gyro1":  # roll and pitch rates from the tilt, yaw from the gyro
            self.omega[:2] = self.rates.omega[:2]
        self._t_last = t

    def _mahony(self, t: float, omega: Array, accel: Array) -> None:
        """R <- R exp(hat(omega + k (d_meas x d_est)) dt): the gyro, pulled towards the
        accelerometer's down direction d_meas = -f/|f| (body axes)."""
        dt = 0.0 if self._t_last is None else t - self._t_last
        down = -accel / max(np.linalg.norm(accel), 1e-9)
        correction = MAHONY_GAIN * np.cross(down, self.rot[2, :])
        self.rot = self.rot @ se3.exp(np.r_[0.0, 0.0, 0.0, (omega + correction) * dt])[:3, :3]
        self.omega = omega

    def measurement(self) -> tuple[Array, float, Array]:
        """(attitude R, depth m, gyro rates rad/s): the estimator's attitude and the raw
        readings; with ``force`` (the accelerometer's specific force, m/s^2) the Kalman
        filter takes depth, rates and force (:class:`geoauv.control.observer.ErrorObserver`)."""
        return self.rot.copy(), self.depth, self.gyro.copy()

    def estimate(self, plan_pose: Array, plan_twist: Array) -> tuple[Array, Array]:
        """(pose 4x4, body twist) the controller sees: attitude, rates, depth and depth rate
        measured; x, y and the horizontal velocity those of the plan."""
        position = np.array([plan_pose[0, 3], plan_pose[1, 3], self.depth])
        velocity = plan_pose[:3, :3] @ plan_twist[:3]
        velocity[2] = self.rates.depth_rate
        twist = np.concatenate((self.rot.T @ velocity, self.omega))
        return se3.pose_matrix(position, self.rot), twist
