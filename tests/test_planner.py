"""The planner: random start/goal pairs flown in full simulation, thruster failures, goals that
cannot be reached, the energy objective, and the CLI round trip through `mission run`."""

import json
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from geoauv import se3
from geoauv.mission import load_mission
from geoauv.planner import Unreachable, available_motions, plan_route, thrust_energy
from geoauv.runner import fly, plan_mission

coord = st.floats(-1.0, 1.0)
depth = st.floats(0.5, 2.0)
pitch = st.floats(-30.0, 30.0)
yaw = st.floats(-180.0, 180.0)
pose = st.tuples(coord, coord, depth, st.just(0.0), pitch, yaw)


def fly_route(routed):
    planned = plan_mission(routed.mission, routed.mission.load_vehicle())
    return planned, fly(planned)


def as_pair(p):
    return np.array(p[:3]), np.radians(p[3:])


def check_reaches(planned, flight, goal):
    end = planned.plan.motions[-1].end
    target = se3.pose_matrix(goal[0], se3.euler_to_matrix(goal[1]))
    assert np.abs(end - target).max() < 1e-9  # the plan ends exactly at the goal
    assert flight.position_error.max() < 1e-6 and flight.attitude_error.max() < 1e-6
    assert np.linalg.norm(flight.sim.position[-1] - goal[0]) < 1e-6
    assert np.abs(flight.sim.body_velocity[-1]).max() < 1e-6  # at rest


@settings(max_examples=10, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(start=pose, goal=pose)
def test_random_goals_are_reached_in_simulation(lauv, start, goal):
    assume(not np.allclose(start, goal, atol=1e-6))
    start, goal = as_pair(start), as_pair(goal)
    routed = plan_route(lauv, start, goal)
    planned, flight = fly_route(routed)
    check_reaches(planned, flight, goal)
    for seg, best in zip(routed.mission.segments, routed.shortest, strict=True):
        assert best <= seg.duration <= 1.011 * best


GOALS = [(0.8, -0.4, 1.4, 0, 0, 60), (0, 0, 1.6, 0, 15, 0), (0, 0, 1.0, 0, 0, -90)]


@pytest.mark.parametrize("failed", [1, 2, 3, 4, 5, 6])
@pytest.mark.parametrize("goal", GOALS)
def test_single_thruster_failures(lauv, failed, goal):
    start, goal = as_pair((0, 0, 1.0, 0, 0, 0)), as_pair(goal)
    try:
        routed = plan_route(lauv, start, goal, failed=(failed,))
    except Unreachable as exc:
        # The explanation names a reason; its nearest goal, if any, is reachable itself.
        assert "unreachable" in str(exc)
        if exc.nearest is not None:
            planned, flight = fly_route(plan_route(lauv, start, exc.nearest, failed=(failed,)))
            check_reaches(planned, flight, exc.nearest)
        assert failed in (1, 2, 3, 4) or "yaw" in str(exc) or "pitch" in str(exc) or (
            "held" in str(exc))
        return
    assert failed not in (5, 6) or goal[1][2] == 0.0  # a lost XL: no yaw left
    planned, flight = fly_route(routed)
    check_reaches(planned, flight, goal)


def test_a_lost_vertical_cannot_hold_depth_with_the_estimated_limits(lauv):
    # By hand: three verticals with zero roll and pitch moment force u3 = 0 and u2 = u4, so
    # u2 = u4 = -(B - W)/2 = -1.373 N, beyond the RCX limit 1.2 N.
    with pytest.raises(Unreachable, match=r"-1\.373 N .* beyond its limit -1\.2 N"):
        plan_route(lauv, as_pair((0, 0, 1, 0, 0, 0)), as_pair((0, 0, 2, 0, 0, 0)), failed=(1,))


def test_lost_xl_keeps_heave_roll_pitch(lauv):
    assert available_motions(lauv, (5,)) == {"heave", "roll", "pitch"}
    assert available_motions(lauv) == {"surge", "heave", "roll", "pitch", "yaw"}


def test_roll_goal_is_explained_with_the_nearest_goal(lauv):
    with pytest.raises(Unreachable, match=r"cannot be held.*along sway.*--to 1,0,1,0,0,0"):
        plan_route(lauv, as_pair((0, 0, 1, 0, 0, 0)), as_pair((1, 0, 1, 20, 0, 0)))


def test_energy_objective_beats_uniform_stretching(lauv):
    start, goal = as_pair((0, 0, 1, 0, 0, 0)), as_pair((1.0, 0.5, 1.5, 0, 0, 45))
    fast = plan_route(lauv, start, goal)
    total = 2.0 * fast.total
    eco = plan_route(lauv, start, goal, objective="energy", total_time=total)
    assert eco.total == pytest.approx(total)
    vehicle = lauv

    def energy(mission):
        return sum(thrust_energy(vehicle, m) for m in mission.plan().motions)

    stretched = [m.with_duration(m.duration * 2.0) for m in fast.mission.plan().motions]
    assert energy(eco.mission) <= sum(thrust_energy(vehicle, m) for m in stretched) + 1e-9
    planned, flight = fly_route(eco)
    check_reaches(planned, flight, goal)


def test_cli_plan_writes_a_mission_that_mission_run_accepts(tmp_path):
    out = tmp_path / "plan"
    proc = subprocess.run([sys.executable, "-m", "geoauv", "plan", "--from", "0,0,1,0,0,0",
                           "--to", "1,1,1.2,0,0,90", "--out", str(out), "--no-figures"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    mission = load_mission(out / "plan.toml")
    assert len(mission.segments) >= 3
    summary = json.loads((out / "summary.json").read_text())
    assert summary["final_simulated"]["position"] == pytest.approx([1, 1, 1.2], abs=1e-6)
    again = subprocess.run([sys.executable, "-m", "geoauv", "mission", "run",
                            str(out / "plan.toml"), "--out", str(tmp_path / "again"),
                            "--no-figures"], capture_output=True, text=True)
    assert again.returncode == 0, again.stderr


def test_cli_unreachable_is_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "geoauv", "plan", "--from", "0,0,1,0,0,0",
                           "--to", "1,0,1.5,0,0,0", "--failed-thrusters", "5", "--out",
                           str(tmp_path / "x")], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert "nearest goal" in proc.stderr and not (tmp_path / "x").exists()
