"""The collocation optimum of the full dynamics (--method collocation), on a 2 m surge.

Independent bounds: the pure surge m x'' + D x'|x'| = +-F (F the largest surge force the
thrusters make holding the vehicle level, an LP over the thrust box) takes 5.00 s
(tests/test_time_scaling.py); the full dynamics may do better by pitching, so the optimum
lies below that, and above the drag-free bang-bang time 2 sqrt(L m / F_all) with every
thruster's limit added up (no attitude can push harder). Its thrust table, flown open loop
in the real integrator (DOP853, not the collocation's polynomials), must end at the goal.
"""

import json
import subprocess
import sys

import numpy as np
import pytest

from geoauv import se3
from geoauv.collocation import optimum
from geoauv.motion import QUINTIC, KinematicMotion, Plan
from geoauv.topp import time_optimal
from tests.test_time_scaling import LEVEL, SURGE_2M, bang_bang_time, surge_force_bounds


def test_the_optimum_of_a_surge_converges_between_the_bounds(lauv):
    motion = KinematicMotion("surge", SURGE_2M, LEVEL, 1.0, QUINTIC)
    prof, duration = time_optimal(lauv, motion)
    best = optimum(lauv, Plan((motion.with_profile(prof).with_duration(duration),)),
                   intervals=12, coarse=6)
    assert best.solver_status == "Solve_Succeeded"
    _, ahead = surge_force_bounds(lauv)
    surge_only = bang_bang_time(lauv.metric[0, 0], lauv.drag[0], ahead, 2.0)
    low, high = lauv.thrust_limits
    everything = np.sum(np.maximum(high, -low))
    floor = 2.0 * np.sqrt(2.0 * np.min(np.diag(lauv.metric)[:3]) / everything)
    assert floor < best.duration < surge_only
    pitch = [se3.matrix_to_euler(se3.quat_to_matrix(q))[1] for q in best.y[:, 3:7]]
    assert np.degrees(np.max(np.abs(pitch))) > 1.0  # what beats the pure surge: pitching
    assert np.all(best.u <= high + 1e-6) and np.all(best.u >= low - 1e-6)
    assert best.end_error_m < 5e-3
    assert best.t[-1] == pytest.approx(best.duration)


def test_cli_collocation_writes_the_optimum_and_its_summary(tmp_path):
    out = tmp_path / "optimum"
    run = subprocess.run([sys.executable, "-m", "geoauv", "plan", "--from", "0,0,1,0,0,0",
                          "--to", "0.5,0,1,0,0,0", "--method", "collocation", "--out", str(out),
                          "--json"], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    info = json.loads((out / "summary.json").read_text())
    assert json.loads(run.stdout) == info | {"folder": str(out)}  # --json: was the text
    assert info["method"] == "collocation" and info["ipopt_status"] == "Solve_Succeeded"
    assert info["duration_s"] < info["decoupling_route_s"] and info["nodes"] == 41
    assert info["open_loop_end_error_m"] < 0.01
    rows = np.loadtxt(out / "optimum.csv", delimiter=",", skiprows=1)
    assert rows.shape == (41, 1 + 13 + 6) and rows[-1, 0] == pytest.approx(info["duration_s"])


def test_the_casadi_model_is_the_cores_right_hand_side_at_sample_states(lauv):
    """The CasADi dynamics of the collocation against geoauv.core.rigid_body.dynamics (the
    simulation's one source of eq. 2.2) at random states and thrusts: r_dot and q_dot
    equal, and its third block, G xi_dot, equal to G times the core's xi_dot. Velocities
    are kept away from 0, where the collocation smooths |xi| by sqrt(xi^2 + 1e-10)."""
    from geoauv.collocation import _dynamics
    from geoauv.core.rigid_body import dynamics, of_vehicle

    f = _dynamics(lauv)
    body = of_vehicle(lauv)
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.normal(size=4)
        xi = rng.choice([-1.0, 1.0], 6) * rng.uniform(0.05, 0.5, 6)
        y = np.concatenate((rng.normal(size=3), q / np.linalg.norm(q), xi))
        u = rng.uniform(-1.0, 1.0, len(lauv.thrusters))
        want = np.empty(13)
        dynamics(y, body, lauv.thruster_matrix @ u, want)
        got = np.asarray(f(y, u)).ravel()
        np.testing.assert_allclose(got[:7], want[:7], atol=1e-12)
        np.testing.assert_allclose(got[7:], lauv.metric @ want[7:], rtol=1e-7, atol=1e-8)
