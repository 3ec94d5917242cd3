"""What the LAUV itself can measure, and the estimate the controller gets from it.

Sensors (body axes x fore, y starboard, z keel), sampled at the telemetry rate (100 Hz) with
the errors of :class:`geoauv.sensing.models.SensorModel`:

* the HiTechnic gyro (NGY1044): yaw rate Omega_3 in deg/s, with bias and white noise, sent in
  0.1 deg/s (``gyro1``, as in the thesis); ``imu3`` is a three-axis gyro with the same errors;
* the HiTechnic accelerometer (NAC1040): specific force f = nu_dot + Omega x nu - g R^T e3 in
  counts (200 = 1 g), clipped at +-2 g, whole counts;
* the depth sensor, a TE MS5837-30BA (Blue Robotics Bar30) on the NXT's I2C port: absolute
  pressure p_surface + rho g z, 0-30 bar, 0.2 mbar (20 Pa = 2 mm of water) resolution,
  10 Pa noise.

``gyro1`` goes through the estimator's step (tilt by atan2 of the accelerometer, yaw by the
integrated gyro, depth from pressure: the kernels of :mod:`geoauv.core.onboard` that the
station's :class:`~geoauv.sensing.estimator.Estimator` and ``mission fly`` use too);
``imu3`` through a complementary (Mahony) filter on SO(3) with the
accelerometer's gravity direction. Nothing onboard measures horizontal position or velocity:
the estimate takes them from the plan (they stay open loop).

The errors of one flight's sensors (:class:`SensorErrors`: noise, and biases added to the
exact reading before noise and quantisation) are the truth vehicle's own: a vehicle file's
optional ``[sensors]`` table (:func:`sensor_errors`), sampled by ``geoauv robust``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from geoauv.core import onboard
from geoauv.core.onboard import MAHONY_GAIN, RATE_FILTER_S  # noqa: F401 (documented here)
from geoauv.options import IMUS  # noqa: F401 (re-exported: the choices)
from geoauv.sensing.models import COUNTS_PER_G, TELEMETRY_HZ, SensorModel
from geoauv.vehicle import GRAVITY

Array = NDArray[np.float64]
CALIBRATION_S = 5.0  # held still at the start while the gyro bias is measured (1 s left the
# bias 0.03 deg/s off, 1 sigma: 2 deg of heading over mission 3; docs/control.md)


def specific_force_reading(counts) -> Array:
    """The accelerometer's counts (200 = 1 g, body axes) as a specific force (m/s^2)."""
    return np.asarray(counts, dtype=float) * GRAVITY / COUNTS_PER_G


@dataclass(frozen=True)
class SensorErrors:
    """The onboard sensors' errors (1 sigma of the white noise, constant biases) of one
    flight; defaults: :class:`~geoauv.sensing.models.SensorModel`'s, no bias. The gyro bias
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

    def model(self, rng: np.random.Generator | None) -> SensorModel:
        """The sensor model with these noise levels (biases: :class:`OnboardSensors`); its
        generator ``rng`` (None: the draws are made before the flight)."""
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
    are meaningful from an accelerometer tilt (its yaw is the integrated gyro)
    (:func:`geoauv.core.onboard.tilt_rates`)."""

    def __init__(self) -> None:
        self._state = onboard.sensor_state()

    @property
    def euler_rate(self) -> Array:
        return self._state.euler_rate

    @property
    def omega(self) -> Array:
        """rad/s, body axes."""
        return self._state.tilt_omega

    @property
    def depth_rate(self) -> float:
        return float(self._state.scalars[6])

    def update(self, t: float, rot: Array, depth: float) -> None:
        """Take the attitude R (body to inertial) and depth (m) measured at time t (s)."""
        onboard.tilt_rates(self._state, float(t), np.ascontiguousarray(rot, dtype=float),
                           float(depth))


def sensors_tuple(imu: str, model: SensorModel, start_yaw: float, errors: SensorErrors,
                  noise: Array) -> onboard.Sensors:
    """The kernels' :class:`geoauv.core.onboard.Sensors` of a flight: ``model``'s noise
    levels, ``errors``' biases, and the draws ``noise`` (samples, 7), one row a sample."""
    pressure = tuple(float(v) for v in (model.surface_pa, model.water_density,
                                        model.pressure_resolution_pa, model.pressure_noise_pa,
                                        *model.pressure_range_pa))
    bias = np.array(errors.accel_bias_counts, float) * GRAVITY / COUNTS_PER_G
    return onboard.Sensors(imu == "imu3", float(model.gyro_bias), float(model.gyro_noise),
                           float(model.accel_noise), tuple(float(v) for v in bias),
                           errors.pressure_bias_pa / (model.water_density * GRAVITY), pressure,
                           float(start_yaw), int(CALIBRATION_S * TELEMETRY_HZ),
                           np.ascontiguousarray(noise, dtype=float))


class OnboardSensors:
    """Sensor readings of a true state and the estimate built from them, one sample at a time
    (:func:`geoauv.core.onboard.update`, the kernel the compiled flight runs).

    ``update(t, state, nu_dot)`` reads the sensors at time t (s), its seven noise draws
    taken from ``model.rng`` (or row ``row`` of the ``noise`` drawn before the flight);
    ``estimate(plan_pose, plan_twist)`` is the pose and body twist the controller sees:
    attitude, angular rates and depth (and its rate) from the sensors, horizontal position
    and velocity from the plan.
    """

    def __init__(self, imu: str, model: SensorModel, start_yaw: float,
                 errors: SensorErrors | None = None, noise: Array | None = None) -> None:
        self.imu, self.model = imu, model
        self._drawn = noise is None
        self.sensors = sensors_tuple(imu, model, start_yaw, errors or SensorErrors(),
                                     np.zeros((1, onboard.NOISE)) if noise is None else noise)
        self.state = onboard.sensor_state()
        self._row = 0

    @property
    def calibrated(self) -> bool:
        return bool(self.state.scalars[3] >= self.sensors.calibration)

    @property
    def rot(self) -> Array:
        return self.state.rot

    @property
    def depth(self) -> float:
        return float(self.state.scalars[0])

    @property
    def force(self) -> Array:
        """The accelerometer's specific force (m/s^2, body axes)."""
        return self.state.force

    def update(self, t: float, state: Array, nu_dot: Array) -> None:
        """Read the sensors at the true state (r, q, xi) and its nu_dot; update the estimate."""
        row = self._row
        if self._drawn:
            self.sensors.noise[0] = self.model.rng.standard_normal(onboard.NOISE)
            row = 0
        onboard.update(self.sensors, self.state, float(t),
                       np.ascontiguousarray(state, dtype=float),
                       np.ascontiguousarray(nu_dot, dtype=float), row)
        self._row += 1

    def measurement(self) -> tuple[Array, float, Array]:
        """(attitude R, depth m, gyro rates rad/s): the estimator's attitude and the raw
        readings; with ``force`` (the accelerometer's specific force, m/s^2) the Kalman
        filter takes depth, rates and force (:class:`geoauv.control.observer.ErrorObserver`)."""
        return self.state.rot.copy(), self.depth, self.state.gyro.copy()

    def estimate(self, plan_pose: Array, plan_twist: Array) -> tuple[Array, Array]:
        """(pose 4x4, body twist) the controller sees: attitude, rates, depth and depth rate
        measured; x, y and the horizontal velocity those of the plan."""
        pose, twist = np.empty((4, 4)), np.empty(6)
        onboard.estimate(self.state, np.ascontiguousarray(plan_pose, dtype=float),
                         np.ascontiguousarray(plan_twist, dtype=float), pose, twist)
        return pose, twist
