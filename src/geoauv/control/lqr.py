"""Finite-horizon, discrete-time, time-varying LQR along a plan (docs/control.md).

Cost sum_k e_k^T Q e_k + du_k^T R du_k + e_N^T Q_N e_N on the error e = (eta, delta) of
:mod:`geoauv.control.linearize` and the thrust correction du = u - u_plan (N). Weights by
Bryson's rule: Q = diag(1 / scale^2) with the error one is willing to see on each axis.
The input is the thruster forces themselves, so a vehicle without sway thrust or with failed
thrusters needs nothing special: B simply has fewer or weaker columns, and the same Riccati
recursion finds what the remaining thrusters (and the restoring couple) can do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import dposv

from geoauv.control.linearize import STATE, discretize, error_jacobians, input_matrix
from geoauv.errors import InputError
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]
OPEN_LOOP_HORIZONTAL = 1.0  # m and m/s: the horizontal scale when nothing measures it
DESIGN_ROTATIONAL_DRAG = 0.0  # share of the model's rotational drag the design counts on
# (0.3 until the disturbance observer: docs/control.md)


@dataclass(frozen=True)
class Weights:
    """Bryson scales of the LQR cost: the error tolerated on each axis (SI, angles in deg).

    ``terminal`` multiplies Q at the end of the plan.
    """

    position_m: float = 0.005
    attitude_deg: float = 0.5
    velocity_m_s: float = 0.05
    rate_deg_s: float = 5.0
    thrust_n: float = 0.3
    terminal: float = 10.0

    FIELDS = ("position_m", "attitude_deg", "velocity_m_s", "rate_deg_s", "thrust_n",
              "terminal")

    def scales(self) -> dict[str, float]:
        """The six scales by name (summary.json's ``lqr_scales``)."""
        return {name: getattr(self, name) for name in self.FIELDS}

    def __post_init__(self) -> None:
        for name in self.FIELDS:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise InputError(f"LQR weight {name} = {value}: expected a positive number")

    def state_cost(self) -> Array:
        """Q (12x12) on (eta_translation, eta_rotation, nu error, Omega error)."""
        scales = ([self.position_m] * 3 + [math.radians(self.attitude_deg)] * 3
                  + [self.velocity_m_s] * 3 + [math.radians(self.rate_deg_s)] * 3)
        return np.diag(1.0 / np.square(scales))

    def input_cost(self, n: int) -> Array:
        """R (n x n) on the thruster-force correction."""
        return np.eye(n) / self.thrust_n**2


def design_model(vehicle: Vehicle) -> Vehicle:
    """The vehicle the gains, the Kalman filter's covariance and the disturbance observer's
    prediction are designed on: the model with its rotational drag scaled by
    ``DESIGN_ROTATIONAL_DRAG`` (0: none). Linearised about a turning plan, quadratic drag is
    damping 2 D |Omega_p| on the rate error -- for the thesis's yaw drag 8 at 0.16 rad/s, a
    rate error gone in 7 ms -- and a design that counts on it applies almost no rate
    feedback; the identification finds drags a thousandth of the thesis's (lauv-as-built).
    Designed without it, the rate feedback is what the vehicle needs when it has none, and
    the disturbance observer (:mod:`geoauv.control.disturbance`) sees the damping of a
    vehicle that has it as an acceleration it cancels in part (docs/control.md)."""
    drag = np.asarray(vehicle.drag, dtype=float)
    return replace(vehicle, drag=np.r_[drag[:3], DESIGN_ROTATIONAL_DRAG * drag[3:]])


def linear_models(vehicle: Vehicle, rotations: Array, twists: Array,
                  dt: float) -> tuple[Array, Array, Array]:
    """ZOH-discretised error dynamics (Ad_k, Bd_k, Gd_k), shapes (N, 12, 12), (N, 12, n) and
    (N, 12, 6), at the plan's attitude ``rotations`` (N, 3, 3) and body twist ``twists``
    (N, 6) of each step; Gd_k is the response to a body acceleration (m/s^2, rad/s^2) held
    over the step (:mod:`geoauv.control.disturbance`)."""
    m_inv, b = vehicle.metric_inverse, input_matrix(vehicle)
    n = b.shape[1]
    inputs = np.zeros((STATE, n + 6))
    inputs[:, :n], inputs[6:, n:] = b, np.eye(6)
    ad, bg = discretize(error_jacobians(vehicle, rotations, twists, m_inv, b)[0],
                        np.broadcast_to(inputs, (len(twists),) + inputs.shape), dt)
    return ad, bg[..., :n], bg[..., n:]


def horizontal_open_loop_costs(weights: Weights, rotations: Array) -> Array:
    """Q_k (N, 12, 12) for onboard feedback, where nothing measures horizontal position or
    velocity: the position and velocity scales apply to depth and the vertical velocity
    only, the horizontal ones get ``OPEN_LOOP_HORIZONTAL`` (m, m/s). The inertial
    weights W = diag(1/h^2, 1/h^2, 1/s^2) become R_p^T W R_p on the body-axis errors
    (R_p eta_translation is the inertial position error to first order), at the plan's
    attitude R_p (N, 3, 3) of each step."""
    q = np.broadcast_to(weights.state_cost(), (len(rotations), 12, 12)).copy()
    for block, scale in ((slice(0, 3), weights.position_m), (slice(6, 9), weights.velocity_m_s)):
        inertial = np.diag(1.0 / np.square([OPEN_LOOP_HORIZONTAL, OPEN_LOOP_HORIZONTAL, scale]))
        q[:, block, block] = np.transpose(rotations, (0, 2, 1)) @ inertial @ rotations
    return q


def gains(a_all: Array, b_all: Array, weights: Weights, q_all: Array | None = None) -> Array:
    """Feedback gains K_k (shape (N, n, 12)), du_k = -K_k e_k, of the N steps (Ad_k, Bd_k)
    from :func:`linear_models` (the plan linearised and discretised at the middle of each
    step). The backward recursion: K = (R + B^T P B)^-1 B^T P A, P <- Q + A^T P (A - B K).
    ``q_all``: a state cost per step (default: the weights' Q at every step).
    """
    q_all = np.broadcast_to(weights.state_cost(), (len(a_all), 12, 12)) if q_all is None \
        else q_all
    r = weights.input_cost(b_all.shape[2])
    p = weights.terminal * q_all[-1]
    out = np.zeros((len(a_all), r.shape[0], 12))
    for k in range(len(a_all) - 1, -1, -1):
        a, b, q = a_all[k], b_all[k], q_all[k]
        pb = p @ b
        _, gain, info = dposv(r + b.T @ pb, pb.T @ a)  # Cholesky: R + B^T P B is positive
        if info:
            raise np.linalg.LinAlgError(f"LQR step {k}: R + B^T P B not positive definite")
        p = q + a.T @ p @ (a - b @ gain)
        p = 0.5 * (p + p.T)
        out[k] = gain
    return out
