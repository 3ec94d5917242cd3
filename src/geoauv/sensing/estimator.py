"""Live orientation from the HiTechnic gyro and accelerometer (thesis Appendix A).

Yaw: the gyro rate, less the bias measured while the vehicle is still at start, integrated over
the vehicle's own clock and wrapped to [−180, 180) degrees, the range of the other two angles
(the thesis's RobotC program wraps to [0, 360): "if the angle exceeds 360 degrees, it is reset
to zero"; the same angle, but then a heading of north jitters between 0 and 360 and every
plot jumps full height).
Roll and pitch from the accelerometer's reading of gravity (counts, 200 = 1 g; body axes x fore,
y starboard, z keel; at rest f = −g in body axes):

* ``atan2`` (default): θ = atan2(a_x, sqrt(a_y² + a_z²)), φ = atan2(−a_y, −a_z): exact for a
  vehicle at rest, any attitude.
* ``thesis``: the linear map x -> 0.45 x of raw counts, θ = 0.45 a_x, φ = −0.45 a_y (deg):
  right at 0 and ±90 degrees (raw = 200 sin θ), up to 18.9 degrees too large between
  (at 50.5 degrees).

Across a loss of telemetry (docs/station.md, "Across a lost link"): a step of the vehicle's
clock up to ``BRIDGE_S`` is integrated at the rate just received (error at most the change of
rate over the step times the step); a longer gap is not integrated (yaw held, ``gaps``
counted); a vehicle clock that goes back, or that jumps by more than the receiver's own clock
saw pass (``CLOCK_SLIP_S``), is a restarted vehicle: the yaw starts again from the start
heading (``start_yaw``), as at the first start (``restarts`` counted), the gyro bias is kept.

Both are tilt from gravity: while the vehicle accelerates they include its acceleration.

Depth (m, +down) from the depth sensor's absolute pressure: the hydrostatic law
p = p_surface + ρ g z solved for z (``depth_from_pressure``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from geoauv.core import onboard
from geoauv.sensing.models import Reading

CALIBRATION_SAMPLES = 100  # 1 s at 100 Hz (the station and mission fly ask for more)
BRIDGE_S = 1.0  # the longest step of the vehicle's clock integrated (a short gap bridged)
CLOCK_SLIP_S = 1.0  # vehicle and receiver clocks disagreeing by more over a gap: restarted
METHODS = ("atan2", "thesis")
SURFACE_PA = 101325.0  # standard atmosphere at the surface (Pa)
WATER_DENSITY = 1000.0  # kg/m^3, fresh water


@dataclass
class Orientation:
    roll: float  # deg
    pitch: float  # deg
    yaw: float  # deg, [-180, 180)
    roll_thesis: float
    pitch_thesis: float
    calibrated: bool
    gyro_bias: float  # deg/s
    depth: float | None = None  # m, +down; None without a depth sensor


def depth_from_pressure(pressure_pa: float, surface_pa: float,
                        density: float = WATER_DENSITY) -> float:
    """Depth (m, positive down) under the surface from absolute pressure (Pa):
    z = (p − p_surface) / (ρ g), ρ in kg/m³, g standard gravity."""
    return onboard.depth_from_pressure(float(pressure_pa), float(surface_pa), float(density))


def wrap180(angle: float) -> float:
    """An angle in degrees wrapped to [−180, 180)."""
    return onboard.wrap180(float(angle))


def break_at_wraps(angles) -> np.ndarray:
    """Angles (deg) wrapped to [−180, 180) for a plot, NaN where consecutive samples jump by
    more than 180 degrees (a wrap), so that the line breaks instead of crossing the plot."""
    a = (np.asarray(angles, dtype=float) + 180.0) % 360.0 - 180.0
    out = a.copy()
    out[1:][np.abs(np.diff(a)) > 180.0] = np.nan
    return out


def tilt_atan2(accel: tuple[int, int, int]) -> tuple[float, float]:
    """(roll, pitch) in degrees from the accelerometer counts, exact at rest."""
    return onboard.tilt(*(float(a) for a in accel))


def tilt_thesis(accel: tuple[int, int, int]) -> tuple[float, float]:
    """(roll, pitch) in degrees by the thesis's x -> 0.45 x of raw counts."""
    return -0.45 * accel[1], 0.45 * accel[0]


@dataclass
class Estimator:
    """Feed telemetry in order with ``update``; read ``orientation``."""

    method: str = "atan2"
    calibration_samples: int = CALIBRATION_SAMPLES
    calibration_s: float | None = None  # instead: this long on the vehicle's clock
    surface_pa: float = SURFACE_PA
    density: float = WATER_DENSITY
    yaw: float = 0.0
    bias: float = 0.0
    start_yaw: float = 0.0  # deg: the heading a (re)started vehicle is taken to have
    gaps: int = 0  # steps of the vehicle's clock beyond BRIDGE_S (not integrated)
    restarts: int = 0  # vehicle clock restarts seen
    _samples: list[float] = field(default_factory=list)
    _calibrated_s: float = 0.0  # vehicle time covered by the calibration samples
    _last_ms: int | None = None
    _last_arrival: float | None = None
    orientation: Orientation | None = None

    @property
    def calibrated(self) -> bool:
        """The gyro's bias is measured: ``calibration_samples`` samples, or, when
        ``calibration_s`` is given, that long of the vehicle's clock (any telemetry rate)."""
        if self.calibration_s is not None:
            return len(self._samples) >= 2 and self._calibrated_s >= self.calibration_s - 1e-9
        return len(self._samples) >= self.calibration_samples

    def _step(self, vehicle_ms: int, arrival: float | None) -> float | None:
        """The step of the vehicle's clock to integrate over (s), or None: the first sample,
        a gap beyond BRIDGE_S, or a restarted vehicle (yaw back to ``start_yaw``)."""
        if self._last_ms is None:
            return None
        ms = (vehicle_ms - self._last_ms) % 2**32
        dt = ms / 1000.0
        if ms >= 2**31:  # the clock went back
            return self._restarted()
        if dt <= BRIDGE_S:
            return dt
        if (arrival is not None and self._last_arrival is not None
                and abs(dt - (arrival - self._last_arrival)) > CLOCK_SLIP_S):
            return self._restarted()
        self.gaps += 1
        return None

    def _restarted(self) -> None:
        self.restarts += 1
        self.yaw = self.start_yaw
        return None

    def restart_clock(self) -> None:
        """The next sample starts a new stretch of time (a replay was moved): no integration
        across the jump."""
        self._last_ms = None

    def start_heading(self, yaw: float) -> None:
        """Heading now and after a vehicle restart: ``yaw`` (deg)."""
        self.yaw = self.start_yaw = wrap180(yaw)

    def update(self, t: Reading, arrival: float | None = None) -> Orientation:
        """Take one telemetry sample, ``arrival`` the receiver's clock (s, monotonic) when it
        came (None offline: no restart check against a second clock)."""
        step = self._step(t.vehicle_ms, arrival)
        if not self.calibrated:
            if step is not None and self._samples:
                self._calibrated_s += step
            self._samples.append(t.gyro_deg_s)
            if self.calibrated:
                self.bias = sum(self._samples) / len(self._samples)
        elif step is not None:
            self.yaw = wrap180(self.yaw + (t.gyro_deg_s - self.bias) * step)
        self._last_ms, self._last_arrival = t.vehicle_ms, arrival
        roll, pitch = tilt_atan2(t.accel)
        roll_t, pitch_t = tilt_thesis(t.accel)
        if self.method == "thesis":
            roll, pitch = roll_t, pitch_t
        depth = (depth_from_pressure(t.pressure_pa, self.surface_pa, self.density)
                 if t.pressure_pa else None)
        self.orientation = Orientation(roll, pitch, self.yaw, roll_t, pitch_t, self.calibrated,
                                       self.bias, depth)
        return self.orientation
