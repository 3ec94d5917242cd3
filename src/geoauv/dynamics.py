"""Equations of motion of the submerged rigid body, in both forms of thesis section 2.

Everything is in the body frame: xi = (nu, Omega) (m/s, rad/s), generalized forces
sigma = (phi_1..3, tau_1..3) (N, N m). Both forms give the body acceleration xi_dot.

* Coordinate (Fossen) form, eq. (2.2): M xi_dot + C(xi) xi + D(xi) xi + g(eta) = sigma, with
  M = G (rigid body + added mass), Fossen's C(xi) for a general symmetric M, quadratic drag
  D(xi) xi = D |xi| xi and restoring forces g(eta) = -P(R).
* Geometric form, eqs. (2.3)-(2.6): nabla_{gamma'} gamma' = G#(F_drag) + G#(P) + G# sigma, with
  the Levi-Civita connection of G from :mod:`geoauv.connection`.

The coordinate form, the restoring force and the drag are those of the compiled core
(:mod:`geoauv.core.rigid_body`, one source with the simulation); the geometric form is the
independent check of them. Differences from the printed equations are listed in
``docs/thesis-differences.md``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from geoauv.connection import covariant_derivative
from geoauv.core import rigid_body
from geoauv.se3 import hat3
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]


def restoring_force(vehicle: Vehicle, rot: ArrayLike) -> Array:
    """P(R): gravity W at C_G and buoyancy B at C_B as a body-frame generalized force.

    The inertial down axis s3 is k = R^T e3 in body axes; gravity is W k at r_G and buoyancy
    -B k at r_B. This is -g(eta) of Fossen and G times eq. (2.5) of the thesis
    (:func:`geoauv.core.rigid_body.restoring`).
    """
    k = np.asarray(rot, dtype=float)[2, :]
    arm = (vehicle.weight * np.asarray(vehicle.center_of_gravity, dtype=float)
           - vehicle.buoyancy * np.asarray(vehicle.center_of_buoyancy, dtype=float))
    return np.array(rigid_body.restoring(float(k[0]), float(k[1]), float(k[2]),
                                         float(vehicle.weight - vehicle.buoyancy), arm))


def restoring_matrix(vehicle: Vehicle) -> Array:
    """M (6 x 3) with P(R) = M k, k = R^T e3: [(W - B) I; W [r_G]x - B [r_B]x] (the matrix
    of :func:`restoring_force`, for many k at once)."""
    return np.vstack(((vehicle.weight - vehicle.buoyancy) * np.eye(3),
                      vehicle.weight * hat3(vehicle.center_of_gravity)
                      - vehicle.buoyancy * hat3(vehicle.center_of_buoyancy)))


def drag_force(vehicle: Vehicle, xi: ArrayLike) -> Array:
    """F_drag = -(D |xi| xi + L xi), componentwise (eq. 2.4 with |xi| xi in place of xi^2,
    and the linear damping L; :func:`geoauv.core.rigid_body.drag`)."""
    xi = np.asarray(xi, dtype=float)
    return np.array([rigid_body.drag(float(d), float(lin), float(x), 0.0) for d, lin, x
                     in zip(vehicle.drag, vehicle.linear_drag, xi, strict=True)])


def coriolis_matrix(metric: ArrayLike, xi: ArrayLike) -> Array:
    """Fossen's C(xi) for a symmetric 6x6 M (rigid body + added mass), skew-symmetric form.

    C = [[0, -S(M11 v + M12 w)], [-S(M11 v + M12 w), -S(M21 v + M22 w)]].
    """
    m = np.asarray(metric, dtype=float)
    momentum = m @ np.asarray(xi, dtype=float)
    s_p, s_h = hat3(momentum[:3]), hat3(momentum[3:])
    out = np.zeros((6, 6))
    out[:3, 3:] = -s_p
    out[3:, :3] = -s_p
    out[3:, 3:] = -s_h
    return out


def acceleration_coordinate(
    vehicle: Vehicle, rot: ArrayLike, xi: ArrayLike, sigma: ArrayLike
) -> Array:
    """xi_dot from the coordinate form (2.2): M^-1 (sigma - C xi - D|xi| xi + P)
    (:func:`geoauv.core.rigid_body.acceleration`)."""
    k = np.asarray(rot, dtype=float)[2, :]
    out = np.empty(6)
    rigid_body.acceleration(rigid_body.of_vehicle(vehicle), float(k[0]), float(k[1]), float(k[2]),
                            np.ascontiguousarray(xi, dtype=float),
                            np.ascontiguousarray(sigma, dtype=float), out)
    return out


def acceleration_geometric(
    vehicle: Vehicle, rot: ArrayLike, xi: ArrayLike, sigma: ArrayLike
) -> Array:
    """xi_dot from the geometric form (2.6).

    nabla_{gamma'} gamma' = xi_dot + nabla_xi xi (xi read as a left-invariant field), so
    xi_dot = -nabla_xi xi + G#(F_drag + P + sigma).
    """
    force = drag_force(vehicle, xi) + restoring_force(vehicle, rot) + np.asarray(sigma, float)
    return -covariant_derivative(vehicle.metric, xi, xi) + np.linalg.solve(vehicle.metric, force)


def kinetic_energy(metric: ArrayLike, xi: ArrayLike) -> float:
    """1/2 xi^T G xi in J (fluid and body together)."""
    xi = np.asarray(xi, dtype=float)
    return 0.5 * float(xi @ np.asarray(metric, dtype=float) @ xi)


def inertial_momentum(
    metric: ArrayLike, position: ArrayLike, rot: ArrayLike, xi: ArrayLike
) -> Array:
    """Inertial linear and angular momentum (impulse) of body plus fluid, about the origin.

    p_I = R p, h_I = r x R p + R h with (p, h) = G xi; constant without external forces.
    """
    rot = np.asarray(rot, dtype=float)
    momentum = np.asarray(metric, dtype=float) @ np.asarray(xi, dtype=float)
    p_inertial = rot @ momentum[:3]
    h_inertial = np.cross(position, p_inertial) + rot @ momentum[3:]
    return np.concatenate((p_inertial, h_inertial))
