"""Geometric PD on attitude (SO(3) log error) plus depth and surge: the simple baseline that
needs only what the LAUV measures onboard (docs/control.md, "PD").

Added to the plan's generalized force sigma_plan (body axes, N and N m):

    tau   = -J (w_a^2 e_R + 2 zeta w_a e_Omega),   e_R = log(R_p^T R), e_Omega = Omega - Omega_p
    F_z   = -m_3 (w_d^2 e_z + 2 zeta w_d e_zdot)   along the inertial down axis (depth)
    F_1   = -m_1 (w_s^2 e_s + 2 zeta w_s e_nu1)    along the body's surge axis

with J = diag(j1, j2, j3), m_i the metric's diagonal, e_s the surge component of the position
error in the plan's body axes. Each axis is a critically damped (zeta = 1) second-order loop
of natural frequency w on the vehicle's own inertia; sway has no term (no sway thrust).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from geoauv.core import laws
from geoauv.errors import InputError
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PDGains:
    """Natural frequencies (rad/s) of the attitude, depth and surge loops; damping ratio."""

    attitude: float = 6.0
    depth: float = 1.0
    surge: float = 0.5
    damping: float = 1.0

    def __post_init__(self) -> None:
        for name in ("attitude", "depth", "surge", "damping"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise InputError(f"PD gain {name} = {value}: expected a positive number")

    def values(self) -> tuple[float, float, float, float]:
        """(attitude, depth, surge, damping) as the kernels read them (floats: passed by
        value, with no reference count)."""
        return float(self.attitude), float(self.depth), float(self.surge), float(self.damping)


def pd_force(vehicle: Vehicle, gains: PDGains, plan_pose: Array, plan_twist: Array,
             pose: Array, twist: Array) -> Array:
    """The PD correction to sigma (6, body axes) of a measured pose and twist
    (:func:`geoauv.core.laws.pd_force`)."""
    out = np.empty(6)
    laws.pd_force(np.ascontiguousarray(vehicle.metric, dtype=float), gains.values(),
                  *(np.ascontiguousarray(x, dtype=float)
                    for x in (plan_pose, plan_twist, pose, twist)), out)
    return out
