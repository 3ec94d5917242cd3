"""Both forms of the equations of motion agree, and each matches an independent derivation."""

import dataclasses

import numpy as np
import pytest

from geoauv import dynamics, se3
from geoauv.dynamics import acceleration_coordinate, acceleration_geometric, restoring_force

from .conftest import random_spd


def random_state(rng, scale=1.0):
    rot = se3.euler_to_matrix(rng.uniform(-1.4, 1.4, 3))
    return rot, scale * rng.normal(size=6), rng.normal(size=6)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_coordinate_and_geometric_forms_agree_lauv(lauv, rng, sign):
    for _ in range(200):
        rot, xi, sigma = random_state(rng)
        a = acceleration_coordinate(lauv, rot, sign * np.abs(xi), sigma)
        b = acceleration_geometric(lauv, rot, sign * np.abs(xi), sigma)
        assert np.allclose(a, b, rtol=1e-12, atol=1e-12)


def test_coordinate_and_geometric_forms_agree_full_metric(lauv, rng):
    for _ in range(100):
        vehicle = dataclasses.replace(lauv, metric=random_spd(rng),
                                      center_of_gravity=tuple(rng.normal(size=3) * 0.01))
        rot, xi, sigma = random_state(rng)
        assert np.allclose(acceleration_coordinate(vehicle, rot, xi, sigma),
                           acceleration_geometric(vehicle, rot, xi, sigma), rtol=1e-11, atol=1e-12)


def test_thesis_eq_2_3_geodesic_acceleration(lauv, rng):
    # Eq. (2.3) for a diagonal metric: nabla = (nu_dot + M^-1 (Omega x M nu),
    # Omega_dot + J^-1 (Omega x J Omega + nu x M nu)). Free motion: nabla = 0.
    m, j = np.diag(lauv.metric)[:3], np.diag(lauv.metric)[3:]
    free = dataclasses.replace(lauv, drag=np.zeros(6), buoyancy=lauv.weight,
                               center_of_buoyancy=(0.0, 0.0, 0.0))
    for _ in range(50):
        rot, xi, _ = random_state(rng)
        nu, om = xi[:3], xi[3:]
        expected = -np.concatenate((np.cross(om, m * nu) / m,
                                    (np.cross(om, j * om) + np.cross(nu, m * nu)) / j))
        assert np.allclose(acceleration_geometric(free, rot, xi, np.zeros(6)), expected)


def test_drag_opposes_velocity_in_both_signs(lauv):
    for sign in (1.0, -1.0):
        xi = sign * np.array([0.3, 0.2, 0.1, 0.5, 0.4, 0.2])
        assert np.all(np.sign(dynamics.drag_force(lauv, xi)) == -np.sign(xi))
        assert np.allclose(dynamics.drag_force(lauv, xi), -lauv.drag * xi**2 * sign)


def test_restoring_force_matches_thesis_eq_2_5_for_the_lauv(lauv, rng):
    # Thesis eq. (2.5) (times G), with x_G = x_B = y_G = y_B = 0 as for the LAUV.
    w, b = lauv.weight, lauv.buoyancy
    zg, zb = lauv.center_of_gravity[2], lauv.center_of_buoyancy[2]
    for phi, theta, psi in rng.uniform(-1.4, 1.4, (50, 3)):
        s, c = np.sin, np.cos
        printed = np.array([
            -(w - b) * s(theta), (w - b) * c(theta) * s(phi), (w - b) * c(theta) * c(phi),
            -(zg * w - zb * b) * c(theta) * s(phi), -(zg * w - zb * b) * s(theta), 0.0])
        got = restoring_force(lauv, se3.euler_to_matrix([phi, theta, psi]))
        assert np.allclose(got, printed, atol=1e-12)


def test_buoyancy_ahead_of_gravity_lifts_the_bow(lauv):
    # Hand derivation: level vehicle, buoyancy B (upward, -b3) acting at (a, 0, 0):
    # moment r x F = (a, 0, 0) x (0, 0, -B) = (0, a B, 0), positive pitch = bow up.
    # Thesis eq. (2.5), 5th row, prints -(x_G W - x_B B) ... with the opposite sign.
    a = 0.02
    vehicle = dataclasses.replace(lauv, center_of_buoyancy=(a, 0.0, 0.0))
    p = restoring_force(vehicle, np.eye(3))
    assert p[4] == pytest.approx(a * lauv.buoyancy)
    assert p[2] == pytest.approx(lauv.weight - lauv.buoyancy)


def test_coriolis_matrix_is_skew_and_does_no_work(rng):
    for _ in range(20):
        metric, xi = random_spd(rng), rng.normal(size=6)
        c = dynamics.coriolis_matrix(metric, xi)
        assert np.allclose(c, -c.T)
        assert abs(xi @ c @ xi) < 1e-12
