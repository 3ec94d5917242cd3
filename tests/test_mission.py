"""Missions: the thesis's three flown in simulation, every pure motion both ways, clear errors."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from geoauv.errors import MissionFileError, PlanError
from geoauv.mission import load_mission, parse_mission
from geoauv.motion import CUBIC, QUINTIC, Profile
from geoauv.runner import fly, plan_mission

M1, M3, D1, D3 = 4.0021, 7.4976, 7.569, 11.764  # Table 4
NET_BUOYANCY = 24.987 - 22.241


def mission_data(segments, start=(0.0, 0.0, 1.0), euler=(0.0, 0.0, 0.0), profile="cubic"):
    return {"mission": {"name": "test", "vehicle": "lauv", "reparameterization": profile},
            "start": {"position_m": list(start), "euler_deg": list(euler)},
            "segment": segments}


@pytest.mark.parametrize("name", ["mission1", "mission2", "mission3"])
def test_builtin_missions_are_tracked(name):
    flight = fly(plan_mission(load_mission(name)))
    assert flight.position_error.max() < 1e-6
    assert flight.attitude_error.max() < 1e-6


def test_mission1_controls_match_the_thesis_by_hand():
    # Thesis 4.2.1 with its tau rescaled to 2 m (the printed tau reaches 60 m, a typo):
    # sigma_1 = m1 tau'' + D1 tau'^2, sigma_3 = B - W, tau = 2 (3 u^2 - 2 u^3), u = t/60.
    planned = plan_mission(load_mission("mission1"))
    for t in (0.0, 12.0, 30.0, 45.0):
        u = t / 60.0
        tau_d = 2 * (6 * u - 6 * u**2) / 60.0
        tau_dd = 2 * (6 - 12 * u) / 3600.0
        sigma = planned.plan.force(planned.vehicle, t)
        assert sigma == pytest.approx([M1 * tau_dd + D1 * tau_d**2, 0, NET_BUOYANCY, 0, 0, 0],
                                      abs=1e-12)


def test_mission2_ends_at_the_surface_at_rest():
    flight = fly(plan_mission(load_mission("mission2")))
    assert flight.sim.position[-1] == pytest.approx([0, 0, 0], abs=1e-9)
    assert np.abs(flight.sim.body_velocity[-1]).max() < 1e-9
    # Only the vertical thrusters work. At t = 0 they hold B - W less the start of the upward
    # acceleration, m3 tau''(0) = m3 * 6/60^2 for the cubic over 1 m: each a quarter of it.
    assert np.abs(flight.thrust[:, 4:]).max() < 1e-12
    assert flight.thrust[0, :4] == pytest.approx([-(NET_BUOYANCY - M3 * 6 / 3600) / 4] * 4)


PURE = [("surge", 0.5), ("surge", -0.5), ("heave", 0.4), ("heave", -0.4), ("pitch", 30.0),
        ("pitch", -30.0), ("yaw", 90.0), ("yaw", -90.0)]


@pytest.mark.parametrize(("motion", "amount"), PURE)
def test_every_pure_motion_both_ways(motion, amount):
    data = mission_data([{"motion": motion, "amount": amount, "duration_s": 30.0}])
    flight = fly(plan_mission(parse_mission(data, "test.toml")))
    assert flight.position_error.max() < 1e-6 and flight.attitude_error.max() < 1e-6
    end = flight.sim.position[-1] - flight.sim.position[0]
    if motion in ("surge", "heave"):
        assert end[("surge", "heave").index(motion) * 2] == pytest.approx(amount, abs=1e-6)
    else:
        k = ("roll", "pitch", "yaw").index(motion)
        assert np.degrees(flight.sim.euler[-1, k]) == pytest.approx(amount, abs=1e-4)


def test_roll_is_not_realizable_and_says_sway():
    data = mission_data([{"motion": "roll", "amount": 20.0, "duration_s": 30.0}])
    with pytest.raises(PlanError, match=r"segment 1 .*not realizable.*along sway.*from t = "):
        plan_mission(parse_mission(data, "test.toml"))


def test_non_decoupling_segment_is_rejected():
    # surge + yaw: nabla_V V has c1 c6 m1/m2 along sway (Table 2), not actuated.
    data = mission_data([{"motion": {"surge": 1.0, "yaw": 30.0}, "duration_s": 30.0}])
    with pytest.raises(PlanError, match=r"segment 1 .*not decoupling.*along sway.*dvf"):
        plan_mission(parse_mission(data, "test.toml"))


def test_sway_segment_is_not_in_the_span():
    data = mission_data([{"motion": "sway", "amount": 1.0, "duration_s": 30.0}])
    with pytest.raises(PlanError, match=r"part along sway"):
        plan_mission(parse_mission(data, "test.toml"))


def test_thrust_limit_names_thruster_and_shortest_duration():
    data = mission_data([{"motion": "surge", "amount": 2.0, "duration_s": 3.0}])
    with pytest.raises(PlanError, match=r"thruster \d .*beyond its limit.*shortest duration "
                                        r"that keeps every thruster in bounds is (\d+\.\d+) s"
                       ) as info:
        plan_mission(parse_mission(data, "test.toml"))
    shortest = float(info.value.args[0].split("bounds is ")[1].split(" s")[0])
    ok = mission_data([{"motion": "surge", "amount": 2.0, "duration_s": shortest}])
    plan_mission(parse_mission(ok, "test.toml"))  # the advice works
    short = mission_data([{"motion": "surge", "amount": 2.0, "duration_s": shortest * 0.98}])
    with pytest.raises(PlanError):
        plan_mission(parse_mission(short, "test.toml"))


def test_profiles_are_rest_to_rest():
    for prof in (CUBIC, QUINTIC, Profile("custom", "(1 - cos(pi*u))/2")):
        p, dp, _ = prof(np.array([0.0, 1.0]))
        assert p.tolist() == [0.0, 1.0] and np.allclose(dp, 0.0)
    _, _, ddp = QUINTIC(np.array([0.0, 1.0]))
    assert np.allclose(ddp, 0.0)


@pytest.mark.parametrize(("segment", "message"), [
    ({"motion": "surge", "amount": 1.0}, r"missing field 'segment\[1\]\.duration_s'"),
    ({"motion": "surge", "amount": 1.0, "duration_s": -1}, r"duration_s' = -1"),
    ({"motion": "swim", "amount": 1.0, "duration_s": 5}, r"'swim': expected one of surge"),
    ({"motion": "surge", "amount": 1.0, "duration_s": 5, "reparameterization": "u**3"},
     r"reparameterization.*p'\(1\) = 0"),
    ({"motion": "surge", "amount": 1.0, "duration_s": 5, "speed": 3}, r"unknown field"),
    ({"twist": [1, 0, 0], "duration_s": 5}, r"twist.*6 numbers"),
])
def test_malformed_segments(segment, message):
    with pytest.raises(MissionFileError, match=message):
        parse_mission(mission_data([segment]), "bad.toml")


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "geoauv", *args], capture_output=True,
                          text=True, cwd=cwd)


def test_cli_mission_run_writes_everything(tmp_path):
    out = tmp_path / "m1"
    proc = run_cli("mission", "run", "mission1", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    for key in ("mission", "vehicle", "duration_s", "segments", "start", "final_planned",
                "final_simulated", "max_position_error_m", "max_attitude_error_rad",
                "peak_thrust_N", "saturated", "realizable"):
        assert key in summary
    assert summary["final_simulated"]["position"] == pytest.approx([2, 0, 1], abs=1e-6)
    header = (out / "controls.csv").read_text().splitlines()[0].split(",")
    u_names = [f"u_{k}" for k in range(1, 7)]
    assert header[:13] == ["t"] + [f"sigma_{k}" for k in range(1, 7)] + u_names
    traj = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert traj[:3] == ["t", "plan_x", "plan_y"] and "sim_omega_3" in traj
    for fig in ("thrust.png", "velocity_position.png", "pose.png", "path3d.png", "tracking.png"):
        assert (out / fig).stat().st_size > 10_000


def test_cli_failed_run_leaves_nothing(tmp_path):
    bad = tmp_path / "roll.toml"
    bad.write_text('[mission]\nname = "roll"\n[start]\nposition_m = [0, 0, 1]\n'
                   'euler_deg = [0, 0, 0]\n[[segment]]\nmotion = "roll"\namount = 10\n'
                   'duration_s = 20\n')
    proc = run_cli("mission", "run", str(bad), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert "not realizable" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["roll.toml"]


def test_cli_check_and_list():
    assert "mission3" in run_cli("mission", "list").stdout
    proc = run_cli("mission", "check", "mission3", "--json")
    rows = json.loads(proc.stdout)["segments"]
    assert len(rows) == 4 and all(r["shortest_duration_s"] < r["duration_s"] for r in rows)


def test_docs_mission_examples_run(tmp_path):
    docs = Path(__file__).parents[1] / "docs" / "examples"
    examples = sorted(docs.glob("*.toml"))
    assert len(examples) >= 2
    for example in examples:
        proc = run_cli("mission", "check", str(example))
        assert proc.returncode == 0, (example.name, proc.stderr)


def test_folder_named_like_a_builtin_mission_does_not_shadow_it(tmp_path):
    (tmp_path / "mission1").mkdir()  # e.g. the output of an earlier `--out mission1`
    proc = run_cli("mission", "check", "mission1", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr


def test_out_that_is_a_file_is_one_line(tmp_path):
    (tmp_path / "taken").write_text("x")
    proc = run_cli("mission", "run", "mission1", "--out", str(tmp_path / "taken"))
    assert proc.returncode == 2 and "exists and is not a folder" in proc.stderr
    assert proc.stderr.count("\n") == 1


def test_control_table_survives_the_round_trip():
    import tomllib

    data = mission_data([{"motion": "surge", "amount": 0.5, "duration_s": 10.0}])
    data["control"] = {"attitude_deg": 1.5, "thrust_n": 0.2}
    mission = parse_mission(data, "x.toml")
    again = parse_mission(tomllib.loads(mission.to_toml()), "again.toml")
    assert again.control_weights == mission.control_weights
    assert again.control_weights.attitude_deg == 1.5 and again.control_weights.thrust_n == 0.2
    assert parse_mission(tomllib.loads(parse_mission(mission_data(
        data["segment"]), "y.toml").to_toml()), "z.toml").control_weights is None
