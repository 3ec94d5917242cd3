"""Thruster allocation: from body generalized forces sigma to thruster forces u (N).

sigma = T u with T the 6 x n thruster matrix of :attr:`geoauv.vehicle.Vehicle.thruster_matrix`
(column k = [d_k; r_k x d_k], thesis section 4.2).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linprog

from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]
AXES = ("surge", "sway", "heave", "roll", "pitch", "yaw")
AXIS_UNITS = ("N", "N", "N", "N m", "N m", "N m")


def axis_envelope(vehicle: Vehicle) -> Array:
    """Largest pure generalized force along each body axis inside the thrust limits.

    Row k holds (min, max) of sigma_k over lb <= u <= ub with T u = sigma_k e_k (a linear
    program per axis and sign); (0, 0) for an axis the thrusters cannot push alone.
    """
    tm = vehicle.thruster_matrix
    low, high = vehicle.thrust_limits
    bounds = list(zip(low, high, strict=True))
    out = np.zeros((6, 2))
    for k in range(6):
        others = [i for i in range(6) if i != k]
        for col, sign in ((0, -1.0), (1, 1.0)):
            res = linprog(-sign * tm[k], A_eq=tm[others], b_eq=np.zeros(5), bounds=bounds,
                          method="highs")
            out[k, col] = tm[k] @ res.x if res.status == 0 else 0.0
    return np.where(np.abs(out) < 1e-12, 0.0, out)
