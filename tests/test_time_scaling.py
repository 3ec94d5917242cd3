"""Time scaling of kinematic motions: the s'|s'| drag, the exact shortest duration of a fixed
profile, the time-optimal profiles, the thrust polytope, and piecewise profiles in files.

The reference numbers are derived independently: the surge of a level LAUV is the scalar
m x'' + D x'|x'| = F with F between the largest backward and forward surge forces the
thrusters make while holding the vehicle (a linear program over the thrust box itself), which
gives the bang-bang optimum in closed form and the quintic's shortest duration by hand.
"""

import re

import numpy as np
import pytest
from scipy.interpolate import PPoly
from scipy.optimize import linprog

from geoauv import se3
from geoauv.allocation import Allocator
from geoauv.dynamics import restoring_force
from geoauv.errors import InputError, MissionFileError, PlanError
from geoauv.feasibility import bang_bang_time as feasibility_bang_bang
from geoauv.feasibility import duration_floor, margin_left, shortest_duration
from geoauv.mission import Mission, Segment, parse_mission
from geoauv.motion import QUINTIC, KinematicMotion, MotionForce, PiecewiseProfile, Plan, profile
from geoauv.runner import fly, plan_mission
from geoauv.topp import time_optimal

LEVEL = se3.pose_matrix(np.array([0.0, 0.0, 1.0]), np.eye(3))
SURGE_2M = np.array([2.0, 0, 0, 0, 0, 0])


def surge_force_bounds(vehicle, keep=1.0):
    """(most backward, most forward) surge force with the vehicle held level: max/min F with
    T u = F e1 - P(I), keep low <= u <= keep high (an LP over the thrusters, no facets)."""
    tm = vehicle.thruster_matrix
    low, high = (keep * v for v in vehicle.thrust_limits)
    hold = -restoring_force(vehicle, np.eye(3))
    out = []
    for sign in (-1.0, 1.0):
        # variables (u, F): T u - F e1 = hold, maximise sign * F
        a_eq = np.column_stack((tm, -np.eye(6)[:, 0]))
        res = linprog(np.r_[np.zeros(tm.shape[1]), -sign], A_eq=a_eq, b_eq=hold,
                      bounds=list(zip(low, high, strict=True)) + [(None, None)],
                      method="highs")
        assert res.status == 0
        out.append(float(res.x[-1]))
    return out


def bang_bang_time(mass, drag, force, length):
    """Rest-to-rest time of m x'' + D x'|x'| = +-F over ``length`` (full thrust, then full
    reverse thrust): v^2 = F/D (1 - e^{-ax}) accelerating, F/D (e^{a(L-x)} - 1) braking,
    a = 2D/m; they meet at x1 = ln((1 + e^{aL}) / 2) / a; the times are
    m/sqrt(FD) atanh(v1 sqrt(D/F)) and m/sqrt(FD) atan(v1 sqrt(D/F))."""
    a = 2.0 * drag / mass
    x1 = np.log((1.0 + np.exp(a * length)) / 2.0) / a
    v1 = np.sqrt(force / drag * (1.0 - np.exp(-a * x1)))
    k = mass / np.sqrt(force * drag)
    return k * np.arctanh(v1 * np.sqrt(drag / force)) + k * np.arctan(v1 * np.sqrt(drag / force))


def test_bang_bang_formula_against_integration():
    # The closed form against a direct integration of the same scalar ODE.
    from scipy.integrate import solve_ivp

    m, d, f, length = 3.0, 2.0, 1.5, 2.0
    t_total = bang_bang_time(m, d, f, length)
    a = 2 * d / m
    x1 = np.log((1 + np.exp(a * length)) / 2) / a

    def rhs(_t, y):
        push = f if y[0] < x1 else -f
        return [y[1], (push - d * y[1] * abs(y[1])) / m]

    stop = solve_ivp(rhs, (0, 2 * t_total), [0, 0], events=lambda t, y: y[1] if t > 0.1 else 1,
                     rtol=1e-11, atol=1e-12, max_step=1e-3)
    assert stop.t_events[0][0] == pytest.approx(t_total, rel=1e-4)
    assert stop.y_events[0][0][0] == pytest.approx(length, rel=1e-4)


@pytest.mark.parametrize("mass, drag, force, length", [
    (4.0021, 10.0, 2.4, 2.0), (0.019, 0.0024, 0.3, np.pi), (0.0153, 4.0, 0.3, 0.2)])
def test_planner_bang_bang_time_against_integration(mass, drag, force, length):
    # The planner's form (no overflow where e^{aL} does: the LAUV's yaw has aL = 2800)
    # against integrating full force, then full reverse force from a switching point found
    # by root finding (no formula for it); the last case is stiff, aL = 105.
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    def stop_at(switch):
        def rhs(_t, y):
            push = force if y[0] < switch else -force
            return [y[1], (push - drag * y[1] * abs(y[1])) / mass]

        def halt(t, y):
            return y[1] if y[0] > switch else 1.0
        halt.terminal = True
        out = solve_ivp(rhs, (0, 1e3), [0, 0], events=halt, method="LSODA", rtol=1e-10,
                        atol=1e-13, max_step=0.01)
        return out.y_events[0][0][0], out.t_events[0][0]

    switch = brentq(lambda x: stop_at(x)[0] - length, 0.3 * length, length, xtol=1e-12)
    expected = stop_at(switch)[1]
    assert feasibility_bang_bang(mass, drag, force, length) == pytest.approx(expected, 1e-4)
    if length == 2.0:  # and the closed form of the tests, where it does not overflow
        assert feasibility_bang_bang(mass, drag, force, length) == pytest.approx(
            bang_bang_time(mass, drag, force, length), 1e-12)


@pytest.mark.parametrize("margin", [0.0, 0.2])
def test_duration_floor_bounds_the_time_optimal_profile(lauv, margin):
    pitched = se3.pose_matrix(np.array([0, 0, 1.0]), se3.euler_to_matrix([0, 0.2, 0.5]))
    for twist in ([2, 0, 0, 0, 0, 0], [-1.5, 0, 0, 0, 0, 0], [0, 0, 1, 0, 0, 0],
                  [0, 0, -0.7, 0, 0, 0], [0, 0, 0, 0, 0, 2.5], [0, 0, 0, 0, -0.3, 0]):
        for start in (LEVEL, pitched):
            motion = KinematicMotion("m", np.array(twist, float), start, 1.0, QUINTIC)
            best = time_optimal(lauv, motion, margin)
            floor = duration_floor(lauv, motion, margin)
            assert floor > 0 and (best is None or floor <= best[1]), (twist, margin)
    combined = KinematicMotion("m", np.array([1.0, 0, 0.5, 0, 0, 0]), LEVEL, 1.0, QUINTIC)
    assert duration_floor(lauv, combined) == 0.0


def test_backwards_running_profile_is_flown_where_it_was_planned(lauv):
    # p overshoots to 1.75 and runs back: the drag must brake the return (s'|s'|), not push
    # it. With s'^2 the 1 m surge ended at 1.81 m and was reported feasible.
    backwards = profile("3*u**2 - 2*u**3 + 20*u**2*(1-u)**2")
    mission = Mission("back", "", "lauv", np.array([0.0, 0.0, 1.0]), np.zeros(3),
                      (Segment("surge", np.array([1.0, 0, 0, 0, 0, 0]), 30.0, backwards),))
    try:
        planned = plan_mission(mission, lauv)
    except PlanError:
        return  # refusing it is also honest
    flight = fly(planned)
    assert flight.sim.position[-1] == pytest.approx([1.0, 0.0, 1.0], abs=1e-6)


def test_drag_opposes_the_motion_when_the_profile_runs_backwards(lauv):
    backwards = profile("3*u**2 - 2*u**3 + 20*u**2*(1-u)**2")
    motion = KinematicMotion("surge", np.array([1.0, 0, 0, 0, 0, 0]), LEVEL, 30.0, backwards)
    force = MotionForce(lauv, motion)
    t = 0.8 * 30.0  # p'(0.8) < 0: moving backwards
    _, ds, dds = motion.progress(t)
    assert ds < 0
    m1, d1 = lauv.metric[0, 0], lauv.drag[0]
    # by hand: surge force = m1 x'' - D1 x'^2 for x' < 0, gravity and buoyancy have no surge
    assert force(t)[0] == pytest.approx(m1 * dds - d1 * ds * ds, rel=1e-12)


@pytest.mark.parametrize("margin", [0.0, 0.2, 0.4])
def test_quintic_shortest_duration_equals_the_hand_bound(lauv, margin):
    # F(u) T^2 = L (m1 p'' + D1 L p'^2) for the quintic p, inside the LP's force bounds
    back, ahead = surge_force_bounds(lauv, 1.0 - margin)
    m1, d1, length = lauv.metric[0, 0], lauv.drag[0], 2.0
    u = np.linspace(0, 1, 200001)
    dp, ddp = 30 * u**2 - 60 * u**3 + 30 * u**4, 60 * u - 180 * u**2 + 120 * u**3
    need = length * (m1 * ddp + d1 * length * dp**2)
    t_hand = np.sqrt(max(need.max() / ahead, need.min() / back))
    motion = KinematicMotion("surge", SURGE_2M, LEVEL, 1.0, QUINTIC)
    assert shortest_duration(lauv, motion, margin) == pytest.approx(t_hand, rel=1e-3)


@pytest.mark.parametrize("margin", [0.0, 0.2])
def test_time_optimal_surge_is_within_one_percent_of_bang_bang(lauv, margin):
    back, ahead = surge_force_bounds(lauv, 1.0 - margin)
    assert back == pytest.approx(-ahead)  # symmetric XL motors
    bound = bang_bang_time(lauv.metric[0, 0], lauv.drag[0], ahead, 2.0)
    motion = KinematicMotion("surge", SURGE_2M, LEVEL, 1.0, QUINTIC)
    prof, duration = time_optimal(lauv, motion, margin)
    assert bound <= duration <= 1.01 * bound
    if margin == 0.0:
        assert duration <= 5.05 and bound == pytest.approx(5.00, abs=0.005)
    assert isinstance(prof.ppoly, PPoly)
    assert prof.ppoly(1.0) == pytest.approx(1.0) and prof.ppoly(0.0) == 0.0


def test_shortest_duration_equals_the_lp_with_explicit_null_space(lauv):
    # A pitched arc (mission 3's first motion) with a margin: the LP max w over (w, z_j), the
    # allocation u_j = T^+ sigma_j + N z_j written out, against the facet solution.
    start = se3.pose_matrix(np.array([0, 0, 1.2]), se3.euler_to_matrix(np.radians([0, 45, 0])))
    motion = KinematicMotion("arc", np.array([1.0, 0, 0, 0, np.radians(-45), 0]), start, 1.0,
                             QUINTIC)
    samples, margin = 101, 0.1
    alloc = Allocator(lauv)
    force = MotionForce(lauv, motion)
    p, dp, ddp = QUINTIC(np.linspace(0, 1, samples))
    big_a, big_p = force.scaled(dp, ddp), force.restoring(p)
    null = alloc.null[:, 0]
    rows, rhs = [], []
    for j in range(samples):  # (1-F) low <= pinv (A_j w - P_j) + N z_j <= (1-F) high
        ua, up = alloc.pinv @ big_a[j], alloc.pinv @ big_p[j]
        for k in range(6):
            e = np.zeros(samples + 1)
            e[0], e[1 + j] = ua[k], null[k]
            rows += [e, -e]
            rhs += [(1 - margin) * alloc.high[k] + up[k], -(1 - margin) * alloc.low[k] - up[k]]
    res = linprog(np.r_[-1.0, np.zeros(samples)], A_ub=np.array(rows), b_ub=np.array(rhs),
                  bounds=[(0, None)] + [(None, None)] * samples, method="highs")
    assert res.status == 0
    assert shortest_duration(lauv, motion, margin, samples) == pytest.approx(
        1 / np.sqrt(res.x[0]), rel=1e-6)


@pytest.mark.parametrize("failed", [(), (1,), (5,), (2, 6)])
def test_thrust_polytope_agrees_with_the_bounded_allocation(lauv, rng, failed):
    alloc = Allocator(lauv.without_thrusters(failed))
    for _ in range(300):
        sigma = alloc.matrix @ rng.uniform(1.4 * alloc.low, 1.4 * alloc.high)
        assert alloc.bounded(sigma)[1] == (alloc.load(sigma) <= 1 + 1e-12)


def test_time_optimal_profile_respects_the_margin_and_is_tight(lauv):
    start = se3.pose_matrix(np.array([0, 0, 1.2]), se3.euler_to_matrix(np.radians([0, 45, 0])))
    motion = KinematicMotion("arc", np.array([1.0, 0, 0, 0, np.radians(-45), 0]), start, 1.0,
                             QUINTIC)
    margin = 0.1
    prof, duration = time_optimal(lauv, motion, margin)
    alloc = Allocator(lauv)
    for scale, inside in ((1.0, True), (0.99, False)):
        flown = motion.with_profile(prof).with_duration(scale * duration)
        sigma = MotionForce(lauv, flown).at_times(np.linspace(0, flown.duration, 2001))
        # inside the limits shrunk by (1 - margin) iff sigma / (1 - margin) is inside them
        assert all(alloc.bounded(s / (1 - margin))[1] for s in sigma) == inside
    plan = Plan((motion.with_profile(prof).with_duration(duration),))
    assert margin_left(lauv, plan)[0] == pytest.approx(margin, abs=1e-3)


def test_piecewise_profile_round_trips_through_a_mission_file(lauv):
    motion = KinematicMotion("surge", SURGE_2M, LEVEL, 1.0, QUINTIC)
    prof, duration = time_optimal(lauv, motion)
    mission = Mission("p", "", "lauv", np.array([0.0, 0.0, 1.0]), np.zeros(3),
                      (Segment("surge", SURGE_2M, duration, prof),))
    import tomllib

    again = parse_mission(tomllib.loads(mission.to_toml()), "x.toml")
    u = np.linspace(0, 1, 777)
    for a, b in zip(again.segments[0].profile(u), prof(u), strict=True):
        assert np.allclose(a, b, atol=1e-12)


def test_piecewise_profile_accepts_a_rest_to_rest_spline():
    # 2u^2 up to u = 1/2, then 1 - 2(1 - u)^2: C^1, rest to rest (by hand)
    prof = PiecewiseProfile([0.0, 0.5, 1.0], [[2.0, 0.0, 0.0], [-2.0, 2.0, 0.5]])
    p, dp, ddp = prof(np.array([0.25, 0.75]))
    assert p == pytest.approx([0.125, 0.875]) and dp == pytest.approx([1.0, 1.0])
    assert ddp == pytest.approx([4.0, -4.0])


@pytest.mark.parametrize("breaks, rows, what", [
    ([0.0, 0.5, 1.0], [[2.0, 0.0, 0.0], [-2.0, 2.0, 0.6]], "p(1) = 1"),
    ([0.0, 0.5, 0.75, 1.0], [[2.0, 0.0, 0.0], [-2.0, 2.0, 0.51], [-2.0, 1.0, 0.875]], "jumps"),
    ([0.0, 1.0, 0.5], [[1.0], [1.0]], "increasing"),
])
def test_piecewise_profile_is_checked(breaks, rows, what):
    with pytest.raises(InputError, match=re.escape(what)):
        PiecewiseProfile(breaks, rows)


def test_bad_piecewise_profile_in_a_mission_file_names_the_field():
    data = {"mission": {"name": "x"}, "start": {"position_m": [0, 0, 1], "euler_deg": [0, 0, 0]},
            "segment": [{"motion": "surge", "amount": 1.0, "duration_s": 5.0,
                         "reparameterization": "piecewise", "profile_breaks": [0.0, 1.0],
                         "profile_coefficients": [["a"]]}]}
    with pytest.raises(MissionFileError, match="profile_coefficients"):
        parse_mission(data, "x.toml")


def test_time_optimal_profile_equals_the_lp_over_the_same_grid(lauv):
    # The same discretised problem as a linear program (HiGHS): x_i = s_dot^2 at the grid,
    # constant path acceleration per interval, every facet row at both ends of it; maximise
    # sum x (the time falls as any x_i grows, so where a pointwise greatest feasible x
    # exists, the one TOPP-RA's greedy forward pass builds, both find it). They must agree.
    from scipy.sparse import coo_matrix

    from geoauv.topp import GRID, SAFETY, _profile

    start = se3.pose_matrix(np.array([0, 0, 1.2]), se3.euler_to_matrix(np.radians([0, 45, 0])))
    motion = KinematicMotion("arc", np.array([1.0, 0, 0, 0, np.radians(-45), 0]), start, 1.0,
                             QUINTIC)
    alloc, force = Allocator(lauv), MotionForce(lauv, motion)
    s, d = np.linspace(0, 1, GRID + 1), 1.0 / GRID
    ha = alloc.facets @ force.g_xi
    hb = alloc.facets @ (force.g_nabla + force.drag)
    room = (1 - SAFETY) * alloc.support + force.restoring(s) @ alloc.facets.T  # g - H c
    i = np.repeat(np.arange(GRID), len(ha))
    f = np.tile(np.arange(len(ha)), GRID)
    blocks, rhs = [], []
    for end in (0, 1):  # ha (x_{i+1} - x_i) / (2d) + hb x_{i+end} <= room_{i+end}
        first = -ha[f] / (2 * d) + (hb[f] if end == 0 else 0)
        second = ha[f] / (2 * d) + (hb[f] if end == 1 else 0)
        blocks.append((first, second))
        rhs.append(room[i + end, f])
    rows = np.arange(2 * len(i))
    vals = np.concatenate([np.r_[a, b] for a, b in blocks])
    cols = np.concatenate([np.r_[i, i + 1]] * 2)
    rr = np.concatenate([np.r_[rows[:len(i)], rows[:len(i)]],
                         np.r_[rows[len(i):], rows[len(i):]]])
    a_ub = coo_matrix((vals, (rr, cols)), shape=(2 * len(i), GRID + 1)).tocsr()
    res = linprog(-np.ones(GRID + 1), A_ub=a_ub, b_ub=np.concatenate(rhs),
                  bounds=[(0, 0)] + [(0, None)] * (GRID - 1) + [(0, 0)], method="highs")
    assert res.status == 0
    _, lp_time = _profile(s, np.maximum(res.x, 0.0))
    assert time_optimal(lauv, motion)[1] == pytest.approx(lp_time, rel=1e-5)
