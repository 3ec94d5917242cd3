"""The Levi-Civita connection: two numeric formulas, sympy, hand-derived entries, the axioms."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from geoauv import se3
from geoauv.connection import (
    METRIC_SYMBOLS,
    christoffel,
    covariant_derivative,
    modified_geodesic_term,
    symbolic_christoffel,
)
from geoauv.dynamics import acceleration_coordinate
from geoauv.simulate import Start, relative, simulate
from geoauv.thesis import compare_table2

from .conftest import random_spd

M1, M2, M3, J1, J2, J3 = 4.0021, 4.3360, 7.4976, 0.0153, 0.2213, 0.0178  # Table 4


def test_koszul_table_equals_ad_formula(rng):
    for _ in range(10):
        g = random_spd(rng)
        gamma = christoffel(g)
        for i, j in np.ndindex(6, 6):
            assert np.allclose(gamma[i, j], covariant_derivative(g, np.eye(6)[i], np.eye(6)[j]))


def test_symbolic_table_equals_numeric(lauv):
    values = dict(zip(METRIC_SYMBOLS, np.diag(lauv.metric), strict=True))
    table, gamma = symbolic_christoffel(), christoffel(lauv.metric)
    for i, j in np.ndindex(6, 6):
        assert np.allclose(np.array(table[i][j].subs(values), dtype=float).ravel(), gamma[i, j])


def test_symbolic_full_metric_equals_numeric(rng):
    g = random_spd(rng, 6).round(3)
    table = symbolic_christoffel(sp.Matrix(g))
    gamma = christoffel(g)
    for i, j in [(0, 2), (3, 4), (5, 1)]:
        assert np.allclose(np.array(table[i][j], dtype=float).ravel(), gamma[i, j])


def test_hand_derived_entries(lauv):
    # By hand from the Koszul formula (derivation in docs/table2.md):
    gamma = christoffel(lauv.metric)
    assert gamma[0, 2] == pytest.approx([0, 0, 0, 0, (M1 - M3) / (2 * J2), 0])  # (1,3)
    assert gamma[3, 1] == pytest.approx([0, 0, (M2 + M3) / (2 * M3), 0, 0, 0])  # (4,2)
    assert gamma[5, 3] == pytest.approx([0, 0, 0, 0, (J1 + J2 - J3) / (2 * J2), 0])  # (6,4)
    assert gamma[2, 4] == pytest.approx([(M3 - M1) / (2 * M1), 0, 0, 0, 0, 0])  # (3,5)


def test_printed_table2_differs_only_at_3_5():
    differing = [(c.i, c.j) for c in compare_table2() if not c.agrees]
    assert differing == [(3, 5)]


def test_thesis_proposition_2_confirms_computed_3_5():
    # The proof of Proposition 2 prints the X1 part of nabla_V V as h3 h5 (m3/m1) (up to its
    # common factor): (3,5) + (5,3) = m3/m1. With the printed (5,3) = (m1 + m3)/(2 m1) this
    # forces (3,5) = (m3 - m1)/(2 m1), the computed value, not the printed (m3 - m2)/(2 m1).
    m1, m3 = sp.symbols("m1 m3", positive=True)
    table = symbolic_christoffel()
    assert sp.simplify(table[2][4][0] + table[4][2][0] - m3 / m1) == 0
    assert sp.simplify(table[2][4][0] - (m3 - m1) / (2 * m1)) == 0


def test_torsion_free_and_metric(rng):
    for _ in range(30):
        g = random_spd(rng)
        x, y, z = rng.normal(size=(3, 6))
        torsion = covariant_derivative(g, x, y) - covariant_derivative(g, y, x) - se3.ad(x) @ y
        assert np.allclose(torsion, 0, atol=1e-12)
        # X G(Y, Z) = 0 for left-invariant fields, so G(nabla_X Y, Z) + G(Y, nabla_X Z) = 0.
        metric = covariant_derivative(g, x, y) @ g @ z + y @ g @ covariant_derivative(g, x, z)
        assert abs(metric) < 1e-11


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_modified_connection_reproduces_dynamics(lauv, rng, sign):
    neutral = dataclasses.replace(lauv, buoyancy=lauv.weight, center_of_buoyancy=(0, 0, 0))
    for _ in range(50):
        xi = sign * np.abs(rng.normal(size=6))
        sigma = rng.normal(size=6)
        rot = se3.euler_to_matrix(rng.uniform(-1, 1, 3))
        expected = -modified_geodesic_term(lauv.metric, lauv.drag, xi) + np.linalg.solve(
            lauv.metric, sigma)
        assert np.allclose(acceleration_coordinate(neutral, rot, xi, sigma), expected)


def test_geodesics_are_force_free_motions(lauv, rng):
    # Integrate the geodesic equation of nabla on SE(3) as a matrix ODE (g' = g hat(xi),
    # xi' = -nabla_xi xi) and compare with the simulator's Fossen right-hand side.
    g_metric = random_spd(rng) * 0.2
    free = dataclasses.replace(lauv, metric=g_metric, drag=np.zeros(6), buoyancy=lauv.weight,
                               center_of_buoyancy=(0, 0, 0))
    xi0 = np.array([0.2, -0.1, 0.3, 0.8, -0.5, 0.6])
    g0 = se3.pose_matrix([0, 0, 1], se3.euler_to_matrix([0.1, 0.2, 0.3]))

    def geodesic(t, y):
        g, xi = y[:16].reshape(4, 4), y[16:]
        return np.concatenate(((g @ se3.hat(xi)).ravel(), -covariant_derivative(g_metric, xi, xi)))

    times = np.linspace(0, 20, 21)
    geo = solve_ivp(geodesic, (0, 20), np.concatenate((g0.ravel(), xi0)), method="DOP853",
                    rtol=1e-11, atol=1e-13, t_eval=times)
    sim = simulate(free, np.zeros(6), 20.0, Start([0, 0, 1], [0.1, 0.2, 0.3], xi0), relative(1e-11),
                   t_eval=times)
    poses = geo.y[:16].T.reshape(-1, 4, 4)
    assert np.allclose(poses[:, :3, 3], sim.position, atol=1e-7)
    assert np.allclose(poses[:, :3, :3], sim.rotation, atol=1e-7)
    assert np.allclose(geo.y[16:].T, sim.body_velocity, atol=1e-7)


def test_cli_connection_json():
    out = subprocess.run([sys.executable, "-m", "geoauv", "connection", "--json", "--symbolic"],
                         capture_output=True, text=True, check=True).stdout
    entries = {(e["i"], e["j"]): e for e in json.loads(out)["entries"]}
    assert len(entries) == 36
    assert entries[(3, 5)]["coefficients"] == pytest.approx([(M3 - M1) / (2 * M1), 0, 0, 0, 0, 0])
    assert entries[(1, 1)]["coefficients"] == pytest.approx([7.569 / M1, 0, 0, 0, 0, 0])
    assert "D1/m1" in entries[(1, 1)]["symbolic"]


def test_cli_connection_input_basis():
    out = subprocess.run([sys.executable, "-m", "geoauv", "connection", "--json", "--basis",
                          "input", "--no-drag"], capture_output=True, text=True, check=True).stdout
    entries = {(e["i"], e["j"]): e for e in json.loads(out)["entries"]}
    # nabla_{I_1} I_3 = nabla_{X_1} X_3 / (m1 m3)
    assert entries[(1, 3)]["coefficients"][4] == pytest.approx((M1 - M3) / (2 * J2) / (M1 * M3))


def test_docs_table2_is_current():
    from pathlib import Path

    from geoauv.thesis import table2_markdown

    doc = (Path(__file__).parents[1] / "docs" / "table2.md").read_text()
    assert table2_markdown() in doc
