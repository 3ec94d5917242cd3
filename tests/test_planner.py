"""The planner: random start/goal pairs checked independently (exact end, inside the margin,
tight), a few flown in full simulation, thruster failures, goals that cannot be reached, the
candidate routes, the energy objective, and the CLI round trip through `mission run`."""

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from geoauv import se3
from geoauv.allocation import Allocator
from geoauv.control.flight import FlightSettings, Tracker
from geoauv.control.flight import fly as fly_closed
from geoauv.mission import load_mission
from geoauv.motion import MotionForce
from geoauv.planner import (
    TRANSLATIONS,
    RouteSettings,
    Unreachable,
    available_motions,
    plan_route,
    thrust_energy,
)
from geoauv.runner import fly, plan_mission

LEVEL_START = (np.array([0.0, 0.0, 1.0]), np.zeros(3))


def fly_route(routed, vehicle=None):
    planned = plan_mission(routed.mission, vehicle or routed.mission.load_vehicle())
    return planned, fly(planned)


def as_pair(p):
    return np.array(p[:3]), np.radians(p[3:])


def stronger(vehicle, factor):
    """The vehicle with every thrust limit multiplied by ``factor``."""
    return replace(vehicle, thrusters=tuple(
        replace(t, motor=replace(t.motor, max_thrust=factor * t.motor.max_thrust,
                                 min_thrust=factor * t.motor.min_thrust))
        for t in vehicle.thrusters))


def neutral(vehicle):
    """The vehicle trimmed neutral: buoyancy = weight, acting at the centre of gravity, so
    every attitude (any roll) is held with no thrust."""
    return replace(vehicle, buoyancy=vehicle.weight,
                   center_of_buoyancy=vehicle.center_of_gravity)


def check_reaches(planned, flight, goal):
    end = planned.plan.motions[-1].end
    target = se3.pose_matrix(goal[0], se3.euler_to_matrix(goal[1]))
    assert np.abs(end - target).max() < 1e-9  # the plan ends exactly at the goal
    assert flight.position_error.max() < 1e-6 and flight.attitude_error.max() < 1e-5
    assert np.linalg.norm(flight.sim.position[-1] - goal[0]) < 1e-6
    assert np.abs(flight.sim.body_velocity[-1]).max() < 1e-6  # at rest


def check_plan_independently(vehicle, routed, goal):
    """What the planner claims, checked without its solvers: the motions end at the goal;
    sampled on 301 points, the bounded allocation keeps every thruster inside its limits
    shrunk by the margin; and each motion is tight: 1 % faster, some sample is outside."""
    plan = routed.mission.plan()
    target = se3.pose_matrix(goal[0], se3.euler_to_matrix(goal[1]))
    assert np.abs(plan.motions[-1].end - target).max() < 1e-9
    alloc = Allocator(vehicle)
    keep = 1.0 - routed.margin
    for motion in plan.motions:
        for scale, inside in ((1.0, True), (0.99, False)):
            flown = motion.with_duration(scale * motion.duration)
            sigma = MotionForce(vehicle, flown).at_times(np.linspace(0, flown.duration, 301))
            fits = all(alloc.bounded(s / keep)[1] for s in sigma)  # stops at the first out
            assert fits == inside, (motion.name, scale)


def random_goals(rng, count, roll):
    for _ in range(count):
        yield (np.r_[rng.uniform(-1.5, 1.5, 2), rng.uniform(0.5, 2.0)],
               np.radians([rng.uniform(-roll, roll), rng.uniform(-30, 30),
                           rng.uniform(-180, 180)]))


def test_fifty_random_goals_with_pitch_are_planned_exactly_and_tightly(lauv, rng):
    for goal in random_goals(rng, 50, 0.0):
        routed = plan_route(lauv, LEVEL_START, goal)
        check_plan_independently(lauv, routed, goal)


def test_random_goals_with_roll_and_margin_on_a_neutral_vehicle(lauv, rng):
    # Roll is one of the LAUV's decoupling motions; what keeps the LAUV from rolling is the
    # sway push of its positive buoyancy. Trimmed neutral, it may roll, and the planner does.
    trimmed = neutral(lauv)
    start = (np.array([0.0, 0.0, 1.0]), np.radians([10.0, -5.0, 0.0]))
    for goal in random_goals(rng, 20, 40.0):
        routed = plan_route(trimmed, start, goal, RouteSettings(margin=0.2))
        assert any(s.twist[3] for s in routed.mission.segments)
        check_plan_independently(trimmed, routed, goal)


def test_a_time_optimal_plan_flies_in_simulation(lauv):
    # (the fifty-goal closed-loop flights are in benchmarks/bench_planner.py)
    goal = as_pair((0.4, -0.3, 1.2, 0, 10, 60))
    routed = plan_route(lauv, LEVEL_START, goal)
    planned, flight = fly_route(routed)
    check_reaches(planned, flight, goal)


@pytest.mark.parametrize("goal", [(-1.2, 0.8, 1.6, 0, 12, -50), (1.5, -1.0, 0.7, 0, -15, 120)])
def test_plans_keep_their_margin_and_fly_closed_loop_on_the_nominal_truth(lauv, goal):
    # the sample the tests keep of benchmarks/bench_planner_flights.py (53 goals there)
    routed = plan_route(lauv, LEVEL_START, as_pair(goal), RouteSettings(margin=0.2))
    planned = plan_mission(routed.mission, lauv)
    tracker = Tracker(planned, FlightSettings())
    ff, alloc = tracker.feedforward, tracker.allocator
    assert np.maximum(ff / alloc.high, ff / alloc.low).max() <= 0.8 + 1e-9
    nominal = fly_closed(planned, lauv, FlightSettings(), tracker)
    assert nominal.flight == "within tolerance" and nominal.saturated_fraction == 0.0
    # (on lauv-as-built the outcome is the controller's: measured by the benchmark)


def test_the_fastest_candidate_route_is_taken(lauv):
    # Each translation is a complete route; the planner takes the least total time.
    goal = as_pair((2.0, 1.0, 1.5, 0, 10, 90))
    routed = plan_route(lauv, LEVEL_START, goal)
    totals = []
    for way in TRANSLATIONS:
        one = plan_route(lauv, LEVEL_START, goal, RouteSettings(translations=(way,)))
        totals.append(one.total)
    assert routed.candidates == len(TRANSLATIONS)
    assert routed.total == pytest.approx(min(totals)) and max(totals) > 1.05 * min(totals)


def test_a_goal_behind_is_reached_stern_first(lauv):
    # 1.5 m straight astern at the same heading: one backward surge, no turn at all
    goal = as_pair((-1.5, 0.0, 1.0, 0, 0, 0))
    routed = plan_route(lauv, LEVEL_START, goal)
    assert [s.twist.tolist() for s in routed.mission.segments] == [[-1.5, 0, 0, 0, 0, 0]]
    turning = plan_route(lauv, LEVEL_START, goal, RouteSettings(translations=("turn-surge-heave",)))
    assert len(turning.mission.segments) == 3 and turning.total > routed.total
    planned, flight = fly_route(routed)
    check_reaches(planned, flight, goal)


@pytest.mark.parametrize("failed", [1, 2, 3, 4])
def test_a_lost_vertical_cannot_hold_depth_with_the_estimated_limits(lauv, failed):
    # By hand: three verticals with zero roll and pitch moment force the one opposite the
    # lost one to 0 and the other two equal: each carries -(B - W)/2 = -1.373 N, beyond the
    # RCX limit 1.2 N. Nothing can be flown (not even holding the start), so no nearest goal.
    with pytest.raises(Unreachable, match=r"start attitude .* -1\.373 N .* beyond its limit "
                       r"-1\.2 N") as exc:
        plan_route(lauv, LEVEL_START, as_pair((0, 0, 2, 0, 0, 0)), RouteSettings(failed=(failed,)))
    assert exc.value.nearest is None


@pytest.mark.parametrize("failed", [1, 2, 3, 4])
def test_a_lost_vertical_with_twice_the_thrust_plans_and_flies(lauv, failed):
    strong = stronger(lauv, 2.0)
    goal = as_pair((0.5, -0.3, 1.3, 0, 0, 60))
    routed = plan_route(strong, LEVEL_START, goal, RouteSettings(failed=(failed,)))
    check_plan_independently(strong.without_thrusters((failed,)), routed, goal)
    if failed == 3:  # one of them flown (the flights take a while)
        planned, flight = fly_route(routed, strong.without_thrusters((failed,)))
        check_reaches(planned, flight, goal)


@pytest.mark.parametrize("failed", [5, 6])
def test_a_lost_xl_motor_flies_the_nearest_goal_it_names(lauv, failed):
    # Without an XL motor no surge and no yaw: only depth, pitch and roll could change, and a
    # pitched attitude pushes in yaw, which nothing can hold; the nearest goal keeps x, y,
    # heading and pitch 0 and takes the depth.
    with pytest.raises(Unreachable,
                       match=r"needs a yaw motion .*reached is 0,0,1\.4,0,0,0 \(position m") as exc:
        plan_route(lauv, LEVEL_START, as_pair((0.8, -0.4, 1.4, 0, 0, 60)),
                   RouteSettings(failed=(failed,)))
    near = exc.value.nearest
    routed = plan_route(lauv, LEVEL_START, near, RouteSettings(failed=(failed,)))
    assert [s.name for s in routed.mission.segments] == ["heave 0.4 m"]
    check_plan_independently(lauv.without_thrusters((failed,)), routed, near)
    if failed == 5:  # one of the two flown (mirror images)
        planned, flight = fly_route(routed)
        check_reaches(planned, flight, near)
    with pytest.raises(Unreachable, match=r"goal attitude cannot be held.* along .*yaw"):
        plan_route(lauv, LEVEL_START, as_pair((0, 0, 1.6, 0, 15, 0)),
                   RouteSettings(failed=(failed,)))


def test_lost_xl_keeps_heave_roll_pitch(lauv):
    assert available_motions(lauv, (5,)) == {"heave", "roll", "pitch"}
    assert available_motions(lauv) == {"surge", "heave", "roll", "pitch", "yaw"}


def test_roll_goal_is_explained_with_the_nearest_goal(lauv):
    with pytest.raises(Unreachable,
                       match=r"cannot be held.*along sway.*reached is 1,0,1,0,0,0 \(position m"):
        plan_route(lauv, as_pair((0, 0, 1, 0, 0, 0)), as_pair((1, 0, 1, 20, 0, 0)))


def test_energy_objective_finds_the_optimal_split(lauv):
    # Two motions (heave 0.6 m, pitch 15 deg) in a given total time: the energy as a function
    # of the first duration, scanned on a grid, has its minimum where SLSQP puts it.
    goal = as_pair((0, 0, 1.6, 0, 15, 0))
    fast = plan_route(lauv, LEVEL_START, goal, RouteSettings(profile="quintic"))
    total = 2.0 * fast.total
    eco = plan_route(lauv, LEVEL_START, goal, RouteSettings(objective="energy", total_time=total))
    assert eco.total == pytest.approx(total)
    alloc = Allocator(lauv)
    heave, pitch = fast.mission.plan().motions

    def energy(first):
        return (thrust_energy(lauv, heave.with_duration(first), 51, alloc)
                + thrust_energy(lauv, pitch.with_duration(total - first), 51, alloc))

    grid = np.linspace(heave.duration, total - pitch.duration, 161)
    scan = np.array([energy(d) for d in grid])
    found = energy(eco.mission.segments[0].duration)
    assert found <= scan.min() * (1 + 1e-4)
    uniform = energy(2.0 * heave.duration)  # every motion stretched by the same factor
    assert scan.min() < uniform - 0.1  # N^2 s: the optimum is not the uniform stretch


def test_cli_plan_writes_a_mission_that_mission_run_accepts(tmp_path):
    out = tmp_path / "plan"
    proc = subprocess.run([sys.executable, "-m", "geoauv", "plan", "--from", "0,0,1,0,0,0",
                           "--to", "0.5,0.5,1.2,0,0,90", "--out", str(out), "--no-figures"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    mission = load_mission(out / "plan.toml")
    assert len(mission.segments) >= 3
    summary = json.loads((out / "summary.json").read_text())
    assert summary["final_simulated"]["position"] == pytest.approx([0.5, 0.5, 1.2], abs=1e-3)
    assert summary["profile"] == "time-optimal" and summary["method"] == "decoupling"
    # flown by the default controller (LQR at 20 Hz): 20 % of each limit kept for feedback
    assert summary["thrust_margin"] == 0.2 and 0 < summary["planning_s"] < 60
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


def test_the_nearest_goal_offered_for_an_unholdable_goal_can_be_planned(lauv):
    """Without thruster 5 the pitched goal cannot be held, and no yaw is left: the goal it
    offers instead must be one the planner then accepts (it once offered a yawed goal)."""
    start = (np.array([0.0, 0.0, 1.0]), np.zeros(3))
    with pytest.raises(Unreachable) as info:
        plan_route(lauv, start, (np.array([2.0, 1.0, 1.5]), np.radians([0, 10, 90])),
                   RouteSettings(failed=(5,)))
    assert info.value.nearest is not None
    routed = plan_route(lauv, start, info.value.nearest, RouteSettings(failed=(5,)))
    assert routed.mission.segments
