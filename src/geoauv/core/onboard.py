"""The onboard sensors and the estimate built from them, one telemetry sample at a time,
compiled: the sensor models (gyro, accelerometer, depth sensor), the estimator's step (gyro
bias held still at the start, yaw by the integrated gyro, tilt by atan2 of the
accelerometer, depth from pressure), the differentiated tilt rates and, for the three-axis
IMU, the complementary (Mahony) filter on SO(3).

Body axes x fore, y starboard, z keel; the readings as the vehicle sends them (gyro deg/s in
0.1 deg/s, accelerometer counts, 200 = 1 g, pressure Pa). The random numbers are drawn
before the flight (``Sensors.noise``, one row of seven standard normal draws a sample: three
gyro, three accelerometer, one pressure), so the compiled loop and its Python reference see
the same draws. :mod:`geoauv.sensing` is the Python face of these kernels (the station's
estimator, the virtual vehicle's sensor models, :class:`geoauv.sensing.onboard.OnboardSensors`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from geoauv.core.lie import euler_angles, euler_rows, fill3, product, rotation_exp

Array = NDArray[np.float64]
GRAVITY = 9.80665  # m/s^2 (geoauv.vehicle.GRAVITY)
COUNTS_PER_G = 200
TELEMETRY_HZ = 100.0  # samples a second
RATE_FILTER_S = 0.2  # time constant of the differentiated tilt and depth (s)
MAHONY_GAIN = 2.0  # 1/s, pull of the accelerometer's gravity direction on the attitude
BRIDGE_S = 1.0  # the longest step of the vehicle's clock integrated (a short gap bridged)
NOISE = 7  # draws a sample: gyro (3), accelerometer (3), pressure (1)


class Sensors(NamedTuple):
    """One flight's onboard sensors: their errors, the estimator's settings and the draws.

    The fixed-size parts are tuples of floats (as :class:`geoauv.core.rigid_body.Body`):
    numba passes them by value, with no reference count (7,200 samples a flight)."""

    imu3: bool  # three-axis gyro and the Mahony filter; False: the HiTechnic yaw gyro
    gyro_bias: float  # deg/s
    gyro_noise: float  # deg/s, 1 sigma
    accel_noise: float  # counts, 1 sigma
    accel_bias: tuple[float, float, float]  # m/s^2, body axes
    depth_bias: float  # m (the pressure bias / (rho g))
    pressure: tuple[float, ...]  # (surface Pa, density kg/m^3, resolution Pa, noise Pa,
    # low Pa, high Pa)
    start_yaw: float  # rad: the heading taken at the end of the calibration
    calibration: int  # samples held still while the gyro bias is measured
    noise: Array  # (samples, NOISE) standard normal draws, one row a sample


class SensorState(NamedTuple):
    """What the estimate holds between samples (arrays, changed in place)."""

    rot: Array  # (3, 3) the estimated attitude
    omega: Array  # (3,) rad/s, the rates the controller sees
    gyro: Array  # (3,) rad/s, the bias-corrected gyro (gyro1: only [2] is read)
    bias3: Array  # (3,) deg/s, the three rates' bias measured still
    force: Array  # (3,) m/s^2, the accelerometer's specific force
    euler_rate: Array  # (3,) rad/s, the filtered derivative of the Euler angles
    tilt_omega: Array  # (3,) rad/s, body rates of that derivative
    last_euler: Array  # (3,) rad
    # [0] depth m, [1] yaw deg, [2] yaw-gyro bias deg/s, [3] samples seen, [4] sum of the
    # yaw gyro while still, [5] last vehicle ms (-1: none), [6] depth rate m/s,
    # [7] last time of the rates (NaN: none), [8] their last depth m, [9] last time (NaN)
    scalars: Array
    readings: Array  # (3, 3) scratch of a sample's readings: gyro deg/s, accelerometer counts
    # (whole numbers), specific force m/s^2 (made once: a flight reads 7,200 samples)


def sensor_state() -> SensorState:
    """A state that has seen no sample."""
    scalars = np.zeros(10)
    scalars[5], scalars[7], scalars[9] = -1.0, np.nan, np.nan
    return SensorState(np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3),
                       np.zeros(3), np.zeros(3), np.zeros(3), scalars, np.zeros((3, 3)))


@njit(cache=True)
def specific_force(y, nu_dot, out):
    """f = nu_dot + Omega x nu - g R^T e3 (m/s^2, body axes) of the state (r, q, xi) with the
    body acceleration nu_dot: what an accelerometer at the centre of gravity reads."""
    qw, qx, qy, qz = y[3], y[4], y[5], y[6]
    s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    k = (s * (qx * qz - qw * qy), s * (qy * qz + qw * qx), 1.0 - s * (qx * qx + qy * qy))
    v1, v2, v3, w1, w2, w3 = y[7], y[8], y[9], y[10], y[11], y[12]
    out[0] = nu_dot[0] + (w2 * v3 - w3 * v2) - GRAVITY * k[0]
    out[1] = nu_dot[1] + (w3 * v1 - w1 * v3) - GRAVITY * k[1]
    out[2] = nu_dot[2] + (w1 * v2 - w2 * v1) - GRAVITY * k[2]


@njit(cache=True)
def accel_counts(force, z, noise_sd, out):
    """The accelerometer's reading (counts, 200 = 1 g) of the specific force (m/s^2): with
    noise ``noise_sd`` z (counts), rounded and clipped to +-200, into out (3, whole numbers:
    int, or float holding them)."""
    for i in range(3):
        counts = COUNTS_PER_G * force[i] / GRAVITY + noise_sd * z[i]
        out[i] = int(min(max(np.round(counts), -COUNTS_PER_G), COUNTS_PER_G))


@njit(cache=True)
def pressure_reading(depth, z, pressure):
    """The depth sensor's reading (Pa) at depth (m, down): p_surface + rho g z with its noise
    (``pressure[3]`` z), resolution and range (:class:`Sensors` ``pressure``)."""
    surface, density, resolution, noise, low, high = (pressure[0], pressure[1], pressure[2],
                                                     pressure[3], pressure[4], pressure[5])
    noisy = surface + density * GRAVITY * depth + noise * z
    return int(min(max(np.round(noisy / resolution) * resolution, low), high))


@njit(cache=True)
def depth_from_pressure(pressure_pa, surface_pa, density):
    """Depth (m, down) under the surface: z = (p - p_surface) / (rho g)."""
    return (pressure_pa - surface_pa) / (density * GRAVITY)


@njit(cache=True)
def wrap180(angle):
    """An angle (deg) wrapped to [-180, 180)."""
    return (angle + 180.0) % 360.0 - 180.0


@njit(cache=True)
def tilt(ax, ay, az):
    """(roll, pitch) (deg) from the accelerometer's counts, exact at rest:
    phi = atan2(-a_y, -a_z), theta = atan2(a_x, sqrt(a_y^2 + a_z^2))."""
    return (np.degrees(np.arctan2(-ay, -az)),
            np.degrees(np.arctan2(ax, np.hypot(ay, az))))


@njit(cache=True)
def clock_step(vehicle_ms, last_ms):
    """The step (s) of the vehicle's clock to integrate over, -1 for none: the first sample
    (``last_ms`` < 0), a clock gone back or a gap beyond BRIDGE_S."""
    if last_ms < 0:
        return -1.0
    ms = (vehicle_ms - last_ms) % 2**32
    if ms >= 2**31 or ms / 1000.0 > BRIDGE_S:
        return -1.0
    return ms / 1000.0


@njit(cache=True, inline="always")
def tilt_rates(st, t, rot, depth):
    """Body rates and depth rate from the measured attitude R and depth: first-order filtered
    (RATE_FILTER_S) derivatives of the zyx Euler angles, Omega = T(euler)^-1 euler_dot
    in scalars (:func:`_tilt_rates` on the state's arrays)."""
    _tilt_rates((st.scalars, st.euler_rate, st.tilt_omega, st.last_euler), t, rot, depth)


@njit(cache=True, inline="always")
def _tilt_rates(arrays, t, rot, depth):
    """:func:`tilt_rates` on the state's arrays (scalars, euler_rate, tilt_omega,
    last_euler): handed over alone, not in the whole state, since each array handed to a
    kernel counts a reference (issue 25: at 7,200 samples a flight)."""
    sc, euler_rate, tilt_omega, last_euler = arrays
    euler = euler_angles(rot)
    if not np.isnan(sc[7]) and t > sc[7]:
        dt = t - sc[7]
        blend = dt / (RATE_FILTER_S + dt)
        for i in range(3):
            diff = (euler[i] - last_euler[i] + np.pi) % (2 * np.pi) - np.pi
            euler_rate[i] += blend * (diff / dt - euler_rate[i])
        sc[6] += blend * ((depth - sc[8]) / dt - sc[6])
        sf, cf, stt, ct = (np.sin(euler[0]), np.cos(euler[0]), np.sin(euler[1]),
                           np.cos(euler[1]))
        rate = euler_rate  # T^-1 = ((1, 0, -s_theta), (0, c_phi, s_phi c_theta),
        # (0, -s_phi, c_phi c_theta)), the inverse of lie.euler_rate_matrix
        tilt_omega[0] = rate[0] - stt * rate[2]
        tilt_omega[1] = cf * rate[1] + sf * ct * rate[2]
        tilt_omega[2] = -sf * rate[1] + cf * ct * rate[2]
    sc[7], sc[8] = t, depth
    for i in range(3):
        last_euler[i] = euler[i]


@njit(cache=True, inline="always")
def _mahony(rot, rates, dt, omega, accel):
    """R <- R exp(hat(omega + k (d_meas x d_est)) dt): the gyro (rad/s), pulled towards the
    accelerometer's down direction d_meas = -f/|f| (counts, body axes); the rates omega
    into ``rates``."""
    a0, a1, a2 = float(accel[0]), float(accel[1]), float(accel[2])
    norm = max(np.sqrt(a0 ** 2 + a1 ** 2 + a2 ** 2), 1e-9)
    d0, d1, d2 = -a0 / norm, -a1 / norm, -a2 / norm
    e0, e1, e2 = rot[2, 0], rot[2, 1], rot[2, 2]
    cross = (d1 * e2 - d2 * e1, d2 * e0 - d0 * e2, d0 * e1 - d1 * e0)
    turn = np.empty(3)
    for i in range(3):
        turn[i] = (omega[i] + MAHONY_GAIN * cross[i]) * dt
    rot[:, :] = product(rot, rotation_exp(turn))
    rates[:] = omega


@njit(cache=True, inline="always")
def read(sensors, y, nu_dot, z, readings):
    """The readings of the true state y (r, q, xi) with body acceleration nu_dot and the
    draws z (NOISE) into ``readings`` (3, 3): the three gyro rates (deg/s, rounded to 0.1),
    the accelerometer's counts (row 2: the specific force it reads, scratch); returns the
    pressure (Pa). Its rows are indexed where they are used, not held as views: a view held
    over a branch counts a reference (7,200 samples a flight, issue 25)."""
    for i in range(3):
        readings[0, i] = np.round(np.degrees(y[10 + i]) + sensors.gyro_bias
                                  + sensors.gyro_noise * z[i], 1)
    specific_force(y, nu_dot, readings[2])
    for i in range(3):
        readings[2, i] += sensors.accel_bias[i]
    accel_counts(readings[2], z[3:6], sensors.accel_noise, readings[1])
    return pressure_reading(y[2] + sensors.depth_bias, z[6], sensors.pressure)


@njit(cache=True, inline="always")
def update(sensors, st, t, y, nu_dot, row):
    """Read the sensors at time t (s) at the true state y and its nu_dot (draws
    ``sensors.noise[row]``) and update the estimate: while still, the gyro biases; then the
    heading from the plan's start (``start_yaw``), the yaw gyro integrated over the vehicle's
    clock, roll and pitch by atan2 of the accelerometer (gyro1) or the Mahony filter (imu3),
    depth from pressure, and the differentiated tilt for the rates no gyro measures."""
    # st's arrays are read where they are used (st.scalars[1], st.readings[0, i]), not held
    # in names: an array held over a branch counts a reference at each sample, one read and
    # used at once does not (issue 25: 7,200 samples a flight)
    calibration, imu3, start_yaw = sensors.calibration, sensors.imu3, sensors.start_yaw
    pressure = read(sensors, y, nu_dot, sensors.noise[row], st.readings)
    ms = int(np.round(t * 1000.0)) & 0xFFFFFFFF
    step = clock_step(ms, int(st.scalars[5]))
    st.scalars[5] = ms
    calibrating = st.scalars[3] < calibration
    yaw_seen = st.scalars[1]  # the estimator's yaw before this sample's calibration, if any
    if calibrating:
        st.scalars[3] += 1.0
        st.scalars[4] += st.readings[0, 2]
        for i in range(3):
            st.bias3[i] += st.readings[0, i]
        if st.scalars[3] >= calibration:
            st.scalars[2] = st.scalars[4] / st.scalars[3]
    elif step >= 0.0:
        st.scalars[1] = wrap180(st.scalars[1] + (st.readings[0, 2] - st.scalars[2]) * step)
        yaw_seen = st.scalars[1]
    roll, pitch = tilt(float(st.readings[1, 0]), float(st.readings[1, 1]),
                       float(st.readings[1, 2]))
    if calibrating and st.scalars[3] >= calibration:  # the flight begins: heading from the plan
        st.scalars[1] = np.degrees(start_yaw) % 360.0
        for i in range(3):
            st.bias3[i] = st.bias3[i] / st.scalars[3]
        r0, r1, r2 = euler_rows(np.radians(roll), np.radians(pitch), start_yaw)
        fill3(st.rot, r0, r1, r2)
    held = st.scalars[3] >= calibration  # the biases measured (before: none subtracted)
    for i in range(3):
        bias = st.bias3[i] if held else 0.0
        st.gyro[i] = np.radians(st.readings[0, i] - bias)
        st.force[i] = st.readings[1, i] * GRAVITY / COUNTS_PER_G
    if not imu3:
        st.gyro[2] = np.radians(st.readings[0, 2] - st.scalars[2])
    if pressure != 0:  # 0: outside the sensor's range, keep the last
        st.scalars[0] = depth_from_pressure(pressure, sensors.pressure[0], sensors.pressure[1])
    if imu3:
        dt = 0.0 if np.isnan(st.scalars[9]) else t - st.scalars[9]
        _mahony(st.rot, st.omega, dt, st.gyro, st.readings[1])
    else:
        r0, r1, r2 = euler_rows(np.radians(roll), np.radians(pitch), np.radians(yaw_seen))
        fill3(st.rot, r0, r1, r2)
        st.omega[2] = np.radians(st.readings[0, 2] - st.scalars[2])
    _tilt_rates((st.scalars, st.euler_rate, st.tilt_omega, st.last_euler), t, st.rot,
                st.scalars[0])
    if not imu3:  # roll and pitch rates from the tilt, yaw from the gyro
        st.omega[0], st.omega[1] = st.tilt_omega[0], st.tilt_omega[1]
    st.scalars[9] = t


@njit(cache=True, inline="always")
def estimate(st, plan_pose, plan_twist, pose, twist):
    """The pose (4x4) and body twist the controller sees, into ``pose``/``twist``: attitude,
    rates, depth and depth rate measured; x, y and the horizontal velocity the plan's."""
    velocity = np.empty(3)
    for i in range(2):
        velocity[i] = (plan_pose[i, 0] * plan_twist[0] + plan_pose[i, 1] * plan_twist[1]
                       + plan_pose[i, 2] * plan_twist[2])
    velocity[2] = st.scalars[6]
    pose[:, :] = 0.0
    pose[:3, :3] = st.rot
    pose[0, 3], pose[1, 3], pose[2, 3] = plan_pose[0, 3], plan_pose[1, 3], st.scalars[0]
    pose[3, 3] = 1.0
    rot = st.rot
    for i in range(3):
        twist[i] = rot[0, i] * velocity[0] + rot[1, i] * velocity[1] + rot[2, i] * velocity[2]
    twist[3:] = st.omega
