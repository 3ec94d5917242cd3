"""Physics of the simulator: conservation laws, terminal speed, self-righting, CLI output."""

import csv
import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from geoauv import dynamics, se3
from geoauv.errors import InputError
from geoauv.simulate import Start, Tolerance, make_rhs, relative, simulate, thrust_function

from .conftest import random_spd


def test_scalar_rhs_matches_both_forms(lauv, rng):
    for metric in (lauv.metric, random_spd(rng)):
        vehicle = dataclasses.replace(lauv, metric=metric, center_of_gravity=(0.01, -0.02, 0.03))
        u = rng.normal(size=6)
        rhs = make_rhs(vehicle, thrust_function(vehicle, u))
        for _ in range(50):
            q = rng.normal(size=4)
            y = np.concatenate((rng.normal(size=3), q, rng.normal(size=6)))
            rot = se3.quat_to_matrix(q)
            out = np.asarray(rhs(0.0, y))
            sigma = vehicle.thruster_matrix @ u
            assert np.allclose(out[7:], dynamics.acceleration_geometric(vehicle, rot, y[7:], sigma))
            assert np.allclose(out[:3], rot @ y[7:10])
            assert np.allclose(out[3:7], se3.quat_derivative(y[3:7], y[10:]))


def test_free_tumbling_conserves_energy_and_momentum(lauv, rng):
    # No drag, B = W, C_B = C_G: Kirchhoff's equations conserve 1/2 xi^T G xi and the inertial
    # impulse (R p, r x R p + R h).
    vehicle = dataclasses.replace(lauv, metric=random_spd(rng) * 0.1, drag=np.zeros(6),
                                  buoyancy=lauv.weight, center_of_buoyancy=(0.0, 0.0, 0.0))
    xi0 = np.array([0.3, -0.2, 0.1, 2.0, -1.5, 1.0])
    res = simulate(vehicle, np.zeros(6), 300.0, Start((0.5, -1, 2), (0.3, -0.4, 1.0), xi0),
                   Tolerance(1e-12, 1e-14), sample_rate=1.0)
    energy = np.array([dynamics.kinetic_energy(vehicle.metric, x) for x in res.body_velocity])
    mom = np.array([dynamics.inertial_momentum(vehicle.metric, p, r, x)
                    for p, r, x in zip(res.position, res.rotation, res.body_velocity, strict=True)])
    assert np.max(np.abs(res.body_velocity[:, 3:] - xi0[3:])) > 0.5  # it really tumbles
    assert np.max(np.abs(energy / energy[0] - 1)) < 1e-9
    assert np.max(np.linalg.norm(mom - mom[0], axis=1)) / np.linalg.norm(mom[0]) < 1e-9


def test_lauv_rises_at_hand_computed_terminal_speed(lauv):
    # Level, at rest, B - W = 24.987 - 22.241 N up: m3 v' = F - D3 v^2 has the solution
    # v(t) = v_t tanh(t sqrt(F D3) / m3) with v_t = sqrt(F / D3) (Table 4 numbers).
    force, d3, m3 = 24.987 - 22.241, 11.764, 7.4976
    v_t = np.sqrt(force / d3)
    res = simulate(lauv, np.zeros(6), 20.0, Start((0, 0, 50.0), (0, 0, 0)), relative(1e-10))
    rise = -res.body_velocity[:, 2]
    assert np.allclose(rise, v_t * np.tanh(res.t * np.sqrt(force * d3) / m3), atol=1e-8)
    assert rise[-1] == pytest.approx(0.48314, abs=1e-5)
    assert np.allclose(res.body_velocity[:, [0, 1, 3, 4, 5]], 0.0, atol=1e-12)


def test_pitched_lauv_rights_itself(lauv):
    # C_B is 1 mm above C_G: the buoyancy couple turns the bow back to level.
    res = simulate(lauv, np.zeros(6), 40.0, Start((0, 0, 500.0), np.radians([0, 30, 0])),
                   relative(1e-10))
    pitch = np.degrees(res.euler[:, 1])
    assert abs(pitch[-1]) < 2.0
    assert np.all(np.abs(pitch[1:]) < 30.0)


@pytest.mark.parametrize(("z_b", "rights"), [(-0.001, True), (0.001, False)])
def test_buoyancy_couple_sign_decides_stability(lauv, z_b, rights):
    # Neutrally buoyant (no rise, so no Munk moment): only the couple B z_B sin(theta) acts.
    vehicle = dataclasses.replace(lauv, buoyancy=lauv.weight, center_of_buoyancy=(0, 0, z_b))
    res = simulate(vehicle, np.zeros(6), 20.0, Start((0, 0, 5.0), np.radians([0, 30, 0])),
                   relative(1e-10))
    pitch = np.degrees(res.euler[:, 1])
    assert (pitch[-1] < 25.0) if rights else (pitch[-1] > 35.0)


def test_constant_table_equals_constant_thrust(lauv):
    u = np.array([-0.7, -0.7, -0.7, -0.7, 0.2, 0.1])
    a = simulate(lauv, u, 10.0, Start((0, 0, 2), (0, 0, 0)))
    b = simulate(lauv, ([0.0, 10.0], np.vstack((u, u))), 10.0, Start((0, 0, 2), (0, 0, 0)))
    c = simulate(lauv, lambda t: u, 10.0, Start((0, 0, 2), (0, 0, 0)))
    assert np.allclose(a.table(), b.table(), atol=1e-12)
    assert np.allclose(a.table(), c.table(), atol=1e-12)


def test_surface_stop(lauv):
    # The default: the run ends where the centre of gravity reaches the surface (1 um above
    # z = 0, so that a plan ending exactly at z = 0 is flown to its end), and says so.
    res = simulate(lauv, np.zeros(6), 30.0, Start((0, 0, 1.0), (0, 0, 0)))
    assert res.position[-1, 2] == pytest.approx(-1e-6, abs=1e-9)
    assert res.t[-1] < 30.0 and res.surfaced
    through = simulate(lauv, np.zeros(6), 30.0, Start((0, 0, 1.0), (0, 0, 0)),
                       stop_at_surface=False)
    assert through.t[-1] == 30.0 and not through.surfaced and through.position[-1, 2] < -1.0


def test_start_above_the_surface_is_refused(lauv):
    with pytest.raises(InputError, match="above the surface"):
        simulate(lauv, np.zeros(6), 10.0, Start((0, 0, -5.0), (0, 0, 0)))


def test_cli_simulate_writes_trajectory_and_summary(tmp_path):
    table = tmp_path / "u.csv"
    table.write_text("t,u_1,u_2,u_3,u_4,u_5,u_6\n0,0,0,0,0,0,0\n5,-0.5,-0.5,-0.5,-0.5,0,0\n")
    proc = subprocess.run(
        [sys.executable, "-m", "geoauv", "simulate", "--start", "0,0,3,0,10,0", "--thrust-table",
         str(table), "--duration", "5", "--out", str(tmp_path / "run")],
        capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    with open(tmp_path / "run" / "trajectory.csv") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["t", "x", "y", "z", "phi", "theta", "psi", "nu_1", "nu_2", "nu_3",
                       "omega_1", "omega_2", "omega_3"]
    assert len(rows) == 52 and float(rows[1][5]) == pytest.approx(np.radians(10))
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["final"]["position"] == pytest.approx([float(v) for v in rows[-1][1:4]])


@pytest.mark.parametrize(("args", "message"), [
    (["--thrust", "1,2", "--duration", "3"], "--thrust = '1,2': expected 6"),
    (["--thrust", "0,0,0,0,0,0", "--duration", "-3"], "--duration: '-3'"),
    (["--thrust", "0,0,0,0,0,0", "--duration", "3", "--start", "0,0,x,0,0,0"], "--start"),
    (["--thrust-table", "missing.csv", "--duration", "3"], "missing.csv: cannot read"),
])
def test_cli_simulate_errors_are_one_line(tmp_path, args, message):
    proc = subprocess.run([sys.executable, "-m", "geoauv", "simulate", *args,
                           "--out", str(tmp_path / "o")], capture_output=True, text=True,
                          cwd=tmp_path)
    assert proc.returncode == 2
    assert message in proc.stderr and proc.stderr.count("\n") == 1


def test_a_reference_integration_failing_before_its_first_sample_is_one_error() -> None:
    """The scipy path (any callable force) ends in InputError naming where it started, not in
    an IndexError, when the solver gives up before the first requested sample (sol.t empty)."""
    import warnings

    from geoauv.simulate import integrate
    from geoauv.vehicle import Vehicle

    lauv = Vehicle.load("lauv")
    y0 = np.zeros(13)
    y0[2], y0[3] = 1.0, 1.0  # 1 m deep, level (unit quaternion)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the overflowing force itself
        with pytest.raises(InputError, match="simulation failed after t = 0 s"):
            integrate(lauv, lambda t: np.full(6, 1e300 if t > 1e-3 else 0.0), y0, (0.0, 1.0),
                      [1.0], Tolerance(1e-9, 1e-12))


def test_a_start_that_is_not_a_start_is_one_line(lauv):
    """simulate(vehicle, thrust, duration, (0, 0, 1), ...) in the earlier signature's order:
    a line naming the field, not an AttributeError from deep inside."""
    with pytest.raises(InputError, match=r"start = 'tuple': expected a Start\(position"):
        simulate(lauv, np.zeros(6), 1.0, (0, 0, 1))
