"""The onboard sensors' models (body axes x fore, y starboard, z keel), sampled at the
telemetry rate: the HiTechnic gyro (deg/s, bias and white noise), the HiTechnic accelerometer
(specific force f = nu_dot + Omega x nu - g R^T e3 in counts, 200 = 1 g, clipped to +-200) and
the depth sensor (absolute pressure p_surface + rho g z, with noise, resolution and range).

Below both the simulated flights (:mod:`geoauv.control.flight`) and the station's virtual
vehicle (:mod:`geoauv.station.virtual`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from geoauv.core import onboard


class Reading(NamedTuple):
    """The sensors' readings of one telemetry sample, as the vehicle sends them (the station's
    :class:`geoauv.station.protocol.Telemetry` carries the same fields)."""

    gyro_deg_s: float  # yaw rate, 0.1 deg/s resolution
    accel: tuple[int, int, int]  # specific force, counts (200 = 1 g), body axes
    vehicle_ms: int  # the vehicle's clock, ms (wraps at 2^32)
    pressure_pa: int  # absolute pressure, Pa


TELEMETRY_HZ = onboard.TELEMETRY_HZ
COUNTS_PER_G = onboard.COUNTS_PER_G


@dataclass
class SensorModel:
    """HiTechnic gyro and accelerometer errors (deg/s, counts), the depth sensor (Pa: an
    MS5837-30BA's 0.2 mbar resolution and 0-30 bar range) and their noise generator."""

    gyro_bias: float = 1.2
    gyro_noise: float = 0.3
    accel_noise: float = 1.0
    surface_pa: float = 101325.0  # air pressure at the surface
    water_density: float = 1000.0  # kg/m^3
    pressure_resolution_pa: float = 20.0
    pressure_noise_pa: float = 10.0
    pressure_range_pa: tuple[float, float] = (0.0, 3.0e6)
    battery_mv: float = 12600.0  # at rest; each unit of |power| drops it by battery_sag_mv
    battery_sag_mv: float = 4.0
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(7))

    def accel_counts(self, force: np.ndarray) -> tuple[int, int, int]:
        """The accelerometer's reading of the specific force ``force`` (m/s², body axes):
        counts (200 = 1 g) with noise, rounded and clipped to +-200."""
        out = np.empty(3, dtype=np.int64)
        onboard.accel_counts(np.ascontiguousarray(force, dtype=float),
                             self.rng.standard_normal(3), float(self.accel_noise), out)
        return tuple(int(v) for v in out)

    def pressure_pa(self, depth_m: float) -> int:
        """The depth sensor's reading at depth z (m, down): absolute pressure
        p_surface + ρ g z (Pa) with its noise, resolution and range."""
        return onboard.pressure_reading(float(depth_m), self.rng.standard_normal(),
                                        np.array([self.surface_pa, self.water_density,
                                                  self.pressure_resolution_pa,
                                                  self.pressure_noise_pa,
                                                  *self.pressure_range_pa], dtype=float))


def specific_force(state: np.ndarray, nu_dot: np.ndarray) -> np.ndarray:
    """f = dv/dt − g in body axes (m/s²): ν' + Ω × ν − R^T (0, 0, g), what an accelerometer
    at the centre of gravity reads, for the state (r, q, ξ) and the body acceleration ν'
    (:func:`geoauv.core.onboard.specific_force`)."""
    out = np.empty(3)
    onboard.specific_force(np.ascontiguousarray(state, dtype=float),
                           np.ascontiguousarray(nu_dot, dtype=float), out)
    return out
