"""Obstacles: boxes and half-spaces in mission and obstacle files, the clearance around the
vehicle's bounding box, the planner routing over a box, and `mission check` naming a
collision with its segment and time."""

import subprocess
import sys

import numpy as np
import pytest

from geoauv import se3
from geoauv.errors import MissionFileError, PlanError
from geoauv.mission import load_mission, parse_mission
from geoauv.obstacles import SURFACE, Obstacle, Obstacles, body_corners, load_obstacles
from geoauv.planner import RouteSettings, Unreachable, plan_route
from geoauv.runner import plan_mission

LEVEL = (np.array([0.0, 0.0, 1.0]), np.zeros(3))
ROCK = Obstacle("rock", "box", low=np.array([0.8, -0.5, 0.9]), high=np.array([1.2, 0.5, 3.0]))


def test_corners_of_a_pitched_box_by_hand():
    # LAUV box 0.19 x 0.13 x 0.08 pitched 90 deg bow up: the bow corner goes to z - 0.095
    pose = se3.pose_matrix(np.array([0.0, 0.0, 1.0]), se3.euler_to_matrix([0, np.pi / 2, 0]))
    corners = body_corners(pose[None], (0.19, 0.13, 0.08))[0]
    assert corners[:, 2].min() == pytest.approx(1.0 - 0.095)
    assert corners[:, 0].max() == pytest.approx(0.04)


def test_half_space_and_box_tests_with_clearance():
    pose = se3.pose_matrix(np.array([0.0, 0.0, 0.1]), np.eye(3))
    corners = body_corners(pose[None], (0.19, 0.13, 0.08))
    # top of the box at z = 0.06: clear of the surface, not with 0.07 m clearance
    assert not SURFACE.intrudes(corners, 0.05)[0] and SURFACE.intrudes(corners, 0.07)[0]
    box = Obstacle("b", "box", low=np.array([0.2, -1, 0]), high=np.array([1, 1, 1]))
    # nose at x = 0.095: 0.105 m from the box
    assert not box.intrudes(corners, 0.1)[0] and box.intrudes(corners, 0.11)[0]


def test_the_planner_routes_over_a_box_in_the_way(lauv):
    obstacles = Obstacles((SURFACE, ROCK), 0.05)
    goal = (np.array([2.0, 0.0, 1.2]), np.zeros(3))
    straight = plan_route(lauv, LEVEL, goal, RouteSettings(obstacles=Obstacles((SURFACE,), 0.05)))
    assert [s.name for s in straight.mission.segments] == ["surge 2 m + heave 0.2 m"]
    routed = plan_route(lauv, LEVEL, goal, RouteSettings(obstacles=obstacles))
    depth = 1.0 + np.cumsum([seg.twist[2] for seg in routed.mission.segments])
    # level over the rock the box bottom z + 0.04 plus 0.05 clearance must stay above 0.9
    assert depth.min() < 0.9 - 0.05 - 0.04
    planned = plan_mission(routed.mission, lauv)  # the written mission keeps the obstacles
    assert any(o.name == "rock" for o in planned.mission.obstacles.items)


def test_a_tall_box_is_passed_sideways(lauv):
    # from above the surface to below the floor: no way over or under, only around
    pillar = Obstacle("pillar", "box", low=np.array([0.8, -0.3, -1.0]),
                      high=np.array([1.2, 0.5, 4.0]))
    floor = Obstacle("floor", "half-space", normal=np.array([0, 0, -1.0]), offset=-3.0)
    goal = (np.array([2.0, 0.0, 1.0]), np.zeros(3))
    routed = plan_route(lauv, LEVEL, goal,
                        RouteSettings(obstacles=Obstacles((SURFACE, pillar, floor), 0.05)))
    plan = routed.mission.plan()
    pos = np.array([plan.pose(t)[:3, 3] for t in np.linspace(0, plan.duration, 4001)])
    beside = (pos[:, 0] > 0.8 - 0.095 - 0.05) & (pos[:, 0] < 1.2 + 0.095 + 0.05)
    # where the centre is level with the pillar in x, it is beside it in y: more than the
    # half width 0.065 m plus the clearance from a face (level, surging along x there)
    side = np.minimum(np.abs(pos[beside, 1] - 0.5), np.abs(pos[beside, 1] + 0.3))
    assert beside.any() and np.all((pos[beside, 1] > 0.5) | (pos[beside, 1] < -0.3))
    assert side.min() > 0.065 + 0.05
    assert np.allclose(pos[:, 2], 1.0)  # no depth change: neither over nor under
    # the short side (y = -0.3) is the way round: the detour stays on the negative side
    assert pos[:, 1].min() < -0.3 and pos[:, 1].max() < 0.5
    assert np.abs(plan.motions[-1].end[:3, 3] - goal[0]).max() < 1e-9
    plan_mission(routed.mission, lauv)  # mission check agrees: clear


def test_an_obstacle_that_cannot_be_passed_is_named(lauv):
    # a wall across a channel (side walls y = +-1), from just below the surface to below the
    # floor: no way over, under or around
    wall = Obstacle("wall", "box", low=np.array([0.8, -5, 0.05]), high=np.array([1.2, 5, 4]))
    floor = Obstacle("floor", "half-space", normal=np.array([0, 0, -1.0]), offset=-3.0)
    left = Obstacle("left", "half-space", normal=np.array([0, 1.0, 0]), offset=-1.0)
    right = Obstacle("right", "half-space", normal=np.array([0, -1.0, 0]), offset=-1.0)
    with pytest.raises(Unreachable, match=r"segment 1 .* obstacle 'wall'"):
        plan_route(lauv, LEVEL, (np.array([2.0, 0, 1.0]), np.zeros(3)),
                   RouteSettings(obstacles=Obstacles((SURFACE, wall, floor, left, right), 0.05)))
    with pytest.raises(Unreachable, match=r"goal is within 0 m of obstacle 'surface'"):
        plan_route(lauv, LEVEL, (np.array([1.0, 0, 0.01]), np.zeros(3)))


def test_mission3_ridge_and_ceiling_are_kept_clear():
    mission = load_mission("mission3")
    names = [o.name for o in mission.obstacles.items]
    assert names == ["surface", "ridge", "ceiling"] and mission.obstacles.clearance == 0.03
    plan_mission(mission)  # clear (raises otherwise)


def test_mission_check_names_segment_and_time_of_a_collision(tmp_path):
    text = load_mission("mission3").to_toml().replace("offset_m = 0.3", "offset_m = 0.45")
    path = tmp_path / "low-ceiling.toml"
    path.write_text(text)
    with pytest.raises(PlanError, match=r"segment 3 'arc under a ceiling' .* obstacle "
                       r"'ceiling' .* at t = \d+\.\d\d s"):
        plan_mission(load_mission(path))
    proc = subprocess.run([sys.executable, "-m", "geoauv", "mission", "check", str(path)],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "ceiling" in proc.stderr


@pytest.mark.parametrize("table, field", [
    ({"kind": "cone"}, "kind"),
    ({"kind": "box", "min_m": [0, 0, 0], "max_m": [1, 1, 0]}, "max_m"),
    ({"kind": "half-space", "normal": [0, 0, 0], "offset_m": 1}, "normal"),
    ({"kind": "box", "min_m": [0, 0, 0], "max_m": [1, 1, 1], "colour": "red"}, "colour"),
])
def test_bad_obstacles_name_the_field(tmp_path, table, field):
    path = tmp_path / "obs.toml"
    body = "\n".join(f"{k} = {v!r}".replace("'", '"') for k, v in table.items())
    path.write_text(f"[[obstacle]]\n{body}\n")
    with pytest.raises(MissionFileError, match=field):
        load_obstacles(str(path))


def test_obstacle_file_round_trips_through_the_written_plan(lauv, tmp_path):
    path = tmp_path / "obs.toml"
    path.write_text('clearance_m = 0.05\n[[obstacle]]\nname = "rock"\nkind = "box"\n'
                    "min_m = [0.8, -0.5, 0.9]\nmax_m = [1.2, 0.5, 3.0]\n")
    obstacles = load_obstacles(str(path))
    routed = plan_route(lauv, LEVEL, (np.array([2.0, 0, 1.2]), np.zeros(3)),
                        RouteSettings(obstacles=obstacles))
    import tomllib

    again = parse_mission(tomllib.loads(routed.mission.to_toml()), "plan.toml").obstacles
    assert again.clearance == 0.05 and [o.name for o in again.items] == ["surface", "rock"]
    assert np.array_equal(again.items[1].low, ROCK.low)


def test_exp_along_equals_the_exponential_one_at_a_time(rng):
    for xi in (rng.normal(size=6), np.r_[rng.normal(size=3), 0, 0, 0]):
        s = np.linspace(-1.5, 2.0, 9)
        many = se3.exp_along(xi, s)
        assert np.allclose(many, [se3.exp(v * xi) for v in s], atol=1e-13)


def test_cli_missing_or_bad_obstacle_file_is_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[[obstacle]]\nkind = "cone"\n')
    for path, word in ((tmp_path / "none.toml", "no such file"), (bad, "kind")):
        proc = subprocess.run([sys.executable, "-m", "geoauv", "plan", "--from", "0,0,1,0,0,0",
                               "--to", "1,0,1,0,0,0", "--obstacles", str(path), "--out",
                               str(tmp_path / "x")], capture_output=True, text=True)
        assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and word in proc.stderr
    assert not (tmp_path / "x").exists()
