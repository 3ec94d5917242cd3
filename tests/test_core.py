"""The compiled core (geoauv.core) against the Python references: scipy's integrator and
allocator (GEOAUV_REFERENCE=1), and the kernels' own source run uncompiled (``py_func``).

Where the two integrate, the runs
are chosen well conditioned: the LAUV is open-loop unstable in roll, and a tumbling run
amplifies a 1e-16 change of the initial state to 1e-8 within 30 s (checked in
docs/performance.md), so no two correct implementations agree to 1e-9 there.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from geoauv import se3
from geoauv.allocation import Allocator
from geoauv.core.allocation import allocation, curves, least_violation
from geoauv.core.forcing import profile_eval
from geoauv.core.integrator import hold
from geoauv.core.pieces import profile_pieces
from geoauv.core.rigid_body import of_vehicle
from geoauv.mission import load_mission
from geoauv.motion import QUINTIC, MotionForce, profile
from geoauv.simulate import (
    SURFACE_TOLERANCE_M,
    Start,
    Tolerance,
    integrate,
    planned_forcing,
    relative,
    simulate,
)


def _reference(monkeypatch, fn):
    monkeypatch.setenv("GEOAUV_REFERENCE", "1")
    try:
        return fn()
    finally:
        monkeypatch.delenv("GEOAUV_REFERENCE")


def _states(res):
    return np.column_stack((res.position, res.quaternion, res.body_velocity))


def test_rise_from_rest_60s_matches_reference(lauv, monkeypatch):
    def run():
        return simulate(lauv, np.zeros(6), 60.0, Start((0, 0, 100.0), (0, 0, 0)), relative(1e-9))

    fast, ref = run(), _reference(monkeypatch, run)
    assert fast.t.shape == ref.t.shape == (601,)
    assert np.abs(_states(fast) - _states(ref)).max() <= 1e-9
    assert ref.position[-1, 2] < 99.0  # it did rise: the comparison is not of two rests


def test_thrust_table_with_surface_stop_matches_reference(lauv, monkeypatch):
    thrust = (np.array([0.0, 5.0, 60.0]), np.outer([0.0, 1.0, 1.0], [0.3, 0.3, 0, 0, -0.4, -0.4]))

    def run():
        return simulate(lauv, thrust, 60.0, Start((0, 0, 1.0), np.radians([0, 10, 0])),
                        relative(1e-9), stop_at_surface=True)

    fast, ref = run(), _reference(monkeypatch, run)
    # the stop happened, at the surface (1 um above z = 0)
    assert ref.t[-1] < 60.0 and abs(ref.position[-1, 2] + SURFACE_TOLERANCE_M) < 1e-9
    assert abs(fast.t[-1] - ref.t[-1]) <= 1e-9
    assert np.abs(_states(fast) - _states(ref)).max() <= 1e-9


def test_planned_force_matches_reference(lauv):
    plan = load_mission("mission3").plan()
    for motion in plan.motions:
        force = MotionForce(lauv, motion)
        times = np.linspace(-0.5, motion.duration + 0.5, 57)
        sigma, poses = force.at(times)
        want = np.array([force.reference(t) for t in times])
        assert np.abs(sigma - want).max() <= 1e-12 * max(1.0, np.abs(want).max())
        want_pose = np.array([motion.pose(t) for t in times])
        assert np.abs(poses - want_pose).max() <= 1e-13


def test_planned_flight_matches_reference(lauv, monkeypatch):
    """One mission-3 motion (20 s), allocated and flown, in both paths."""
    motion = load_mission("mission3").plan().motions[0]
    allocator = Allocator(lauv)
    start = motion.start
    y0 = np.concatenate((start[:3, 3], se3.matrix_to_quat(start[:3, :3]), np.zeros(6)))
    times = np.linspace(0.0, motion.duration, 201)

    def run():
        forcing = planned_forcing(MotionForce(lauv, motion), allocator, 0.0)
        return forcing.compiled, integrate(lauv, forcing, y0, (0.0, motion.duration), times,
                                           Tolerance(1e-9, 1e-12))

    (compiled, fast), (compiled_ref, ref) = run(), _reference(monkeypatch, run)
    assert compiled and not compiled_ref
    assert np.abs(_states(fast) - _states(ref)).max() <= 1e-9


def test_profile_pieces_exact_for_polynomials_and_accurate_otherwise():
    breaks, coefs = profile_pieces(QUINTIC)
    assert breaks.size == 2  # one quintic piece
    for u in (0.0, 0.3, 0.77, 1.0):  # 10u^3 - 15u^4 + 6u^5 by hand
        p, dp, ddp = profile_eval(breaks, coefs, u)
        assert p == pytest.approx(10 * u**3 - 15 * u**4 + 6 * u**5, abs=1e-14)
        assert dp == pytest.approx(30 * u**2 - 60 * u**3 + 30 * u**4, abs=1e-14)
        assert ddp == pytest.approx(60 * u - 180 * u**2 + 120 * u**3, abs=1e-13)
    breaks, coefs = profile_pieces(profile("(1 - cos(pi*u))/2"))
    assert breaks.size > 2
    for u in np.linspace(0, 1, 37):
        p, dp, ddp = profile_eval(breaks, coefs, u)
        assert p == pytest.approx((1 - math.cos(math.pi * u)) / 2, abs=1e-12)
        assert dp == pytest.approx(math.pi / 2 * math.sin(math.pi * u), abs=2e-10)
        assert ddp == pytest.approx(math.pi**2 / 2 * math.cos(math.pi * u), abs=5e-10)


def test_piecewise_profile_is_taken_as_it_is():
    """A profile in PPoly layout (the planner's time-optimal ones): p = 2u^2 on [0, 1/2],
    1 - 2(1 - u)^2 on [1/2, 1], constant acceleration then deceleration."""
    quadratic = SimpleNamespace(breaks=np.array([0.0, 0.5, 1.0]),
                                coefficients=np.array([[2.0, 0.0, 0.0], [-2.0, 2.0, 0.5]]))
    breaks, coefs = profile_pieces(quadratic)
    for u in np.linspace(0, 1, 21):
        p, dp, ddp = profile_eval(breaks, coefs, u)
        want = (2 * u**2, 4 * u, 4.0) if u < 0.5 else (1 - 2 * (1 - u) ** 2, 4 * (1 - u), -4.0)
        assert (p, dp, ddp) == pytest.approx(want, abs=1e-15)


def test_hold_rk4_converges_to_the_adaptive_solution(lauv):
    """Fixed-step RK4 under a held force: 4th order, towards DOP853 at rtol 1e-12."""
    sigma = lauv.thruster_matrix @ np.array([-0.8, -0.6, -0.7, -0.5, 0.6, 0.4])
    y0 = np.concatenate(([0, 0, 10.0], se3.euler_to_quat(np.radians([10, 20, 0])), np.zeros(6)))
    exact = integrate(lauv, lambda t: sigma, y0, (0.0, 1.0), [1.0],
                      Tolerance(1e-12, 1e-15)).state()
    errors = [np.abs(hold(y0, np.ascontiguousarray(sigma), of_vehicle(lauv), 1.0, n)
                     - exact).max()
              for n in (40, 80)]
    assert errors[1] < 1e-6
    assert 12 < errors[0] / errors[1] < 20  # 2^4 = 16


def test_stiff_substeps_bound_the_drags_decay_rate_by_hand():
    """RK4's substeps over dt keep h lambda <= 0.5, lambda = 2 D |xi| / m + L / m on a
    diagonal body (d/dxi of -(D |xi| xi + L xi), divided by the mass): yaw drag 3 at
    0.5 rad/s on an inertia 0.5 gives lambda = 6 /s, so 12 substeps over 1 s (h lambda 0.5);
    a linear damping 1.5 adds 3 /s (18 substeps); at rest one."""
    from geoauv.core.integrator import stiff_substeps
    from geoauv.core.rigid_body import body

    metric = np.diag([2.0, 2.0, 2.0, 0.5, 0.5, 0.5])
    quadratic = body(metric, [1.0, 1.0, 1.0, 1.0, 1.0, 3.0], 1.0, 1.0, np.zeros(3),
                     np.zeros(3))
    damped = body(metric, [1.0, 1.0, 1.0, 1.0, 1.0, 3.0], 1.0, 1.0, np.zeros(3), np.zeros(3),
                  [0.0] * 5 + [1.5])
    turning = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.5])
    assert stiff_substeps(quadratic, turning, 1.0) == 12
    assert stiff_substeps(damped, turning, 1.0) == 18
    assert stiff_substeps(quadratic, np.zeros(6), 1.0) == 1


def test_dop853_steps_to_the_drags_kink_of_a_reversed_yaw_by_hand():
    """A yaw at w0 = 0.5 rad/s reversed by a torque -a = -0.3 N m on an inertia I = 0.5 with
    quadratic drag d = 3 (a diagonal body, nothing else moving): I w' = -a - d |w| w, by hand
    w = sqrt(a/d) tan(theta0 - sqrt(a d) t / I) (theta0 = atan(w0 sqrt(d/a))) until it
    crosses zero at t* = I theta0 / sqrt(a d) = 0.5307 s, then -sqrt(a/d) tanh(sqrt(a d)
    (t - t*) / I). At rtol 1e-9 (atol 1e-12) DOP853 with ``kinks`` and scipy's own steps
    (which reject their way through the kink) both meet it within 2e-9, a few of the local
    tolerances rtol |w| (the solution contracts onto -sqrt(a/d)), the first with fewer
    right-hand sides; scipy's DOP853 stepped the same way
    (:func:`geoauv.simulate._solve_with_kinks`) agrees with it to round-off."""
    from geoauv.core.forcing import held
    from geoauv.core.integrator import Tolerance, dop853
    from geoauv.core.rigid_body import body, branch_dynamics
    from geoauv.simulate import _solve_with_kinks

    inertia, drag, a, w0 = 0.5, 3.0, 0.3, 0.5
    yaw = body(np.diag([2.0, 2.0, 2.0, 0.5, 0.5, inertia]), [1.0] * 5 + [drag], 1.0, 1.0,
               np.zeros(3), np.zeros(3))
    sigma = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -a])
    y0 = np.r_[0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, w0]
    t = np.linspace(0.05, 2.0, 40)
    theta0, rate = math.atan(w0 * math.sqrt(drag / a)), math.sqrt(a * drag) / inertia
    t_kink = theta0 / rate
    assert t_kink == pytest.approx(0.5307, abs=1e-4)
    exact = np.where(t <= t_kink, math.sqrt(a / drag) * np.tan(theta0 - rate * t),
                     -math.sqrt(a / drag) * np.tanh(rate * (t - t_kink)))
    runs = {kinks: dop853(y0, 0.0, 2.0, t, Tolerance(1e-9, 1e-12, kinks), False, yaw,
                          held(sigma)) for kinks in (False, True)}
    for ys, count, status, *_ in runs.values():
        assert status == 0 and count == t.size
        assert np.abs(ys[:, 7:12]).max() == 0.0  # only the yaw rate moves
        assert np.abs(ys[:, 12] - exact).max() <= 2e-9
    kinked = runs[True][0]
    assert runs[True][5] < runs[False][5]  # right-hand sides

    def rhs_of(b, force, branch):
        def rhs(_t, y):
            out = np.empty(13)
            branch_dynamics(np.ascontiguousarray(y), b, force, branch, out)
            return out
        return rhs

    times, scipy_steps = _solve_with_kinks(rhs_of, (yaw, sigma), y0, (0.0, 2.0), t,
                                           Tolerance(1e-9, 1e-12, True))
    assert np.array_equal(times, t)
    assert np.abs(scipy_steps - kinked).max() <= 1e-13


def test_filter_prediction_by_rk4_against_dop853(lauv):
    """The Kalman filter's prediction (core.kalman.propagate, RK4 at the drag's substeps)
    against DOP853 at rtol 1e-11 (control.flight._flown_error) over 50 ms steps of mission 3
    from a tracking error of 1-5 cm, 1-3 deg and 0.05 rad/s: within 1e-4 (m, rad, m/s,
    rad/s), under a hundredth of the filter's process noise on a rate over a step
    (observer.ANGULAR_ACCEL_SD * dt = 0.015 rad/s)."""
    from geoauv.control import flight
    from geoauv.runner import plan_mission_ref

    planned = plan_mission_ref("mission3")
    tracker = flight.Tracker(planned, flight.FlightSettings(feedback="onboard"))
    plan, matrix = tracker.plan, tracker.allocator.matrix
    e = np.array([0.02, -0.01, 0.05, 0.02, -0.03, 0.05, 0.01, 0.0, 0.005, 0.05, -0.03, 0.05])
    worst = 0.0
    for k in (0, 200, 500, 900, 1300):
        u = tracker.feedforward[k] + 0.05
        fast = flight._predicted(lauv, matrix, e, u, plan, tracker.t[k], tracker.t[k + 1])
        t0, t1 = tracker.t[k], tracker.t[k + 1]
        exact = flight._flown_error(lauv, matrix, u, (plan.pose(t0) @ se3.exp(e[:6]),
                                                      plan.body_velocity(t0) + e[6:]),
                                    (plan.pose(t1), plan.body_velocity(t1)), (t0, t1), 1e-11)
        assert np.abs(exact - e).max() > 1e-3  # the step moves the error
        worst = max(worst, np.abs(fast - exact).max())
    assert worst <= 1e-4


def test_least_violation_reaches_the_linear_programs_optimum(lauv):
    """Out of limits, the compiled allocation minimises the worst relative thrust as the
    linear program of Allocator._least_violation (HiGHS) does."""
    allocator = Allocator(lauv)
    alloc = allocation(allocator.pinv, allocator.null, allocator.low, allocator.high)
    scale = np.maximum(allocator.high, -allocator.low)
    rng = np.random.default_rng(3)
    for _ in range(20):
        u0 = allocator.pseudo_inverse(lauv.thruster_matrix @ rng.uniform(-3, 3, 6))
        u = u0.copy()
        least_violation(alloc, u)
        want = allocator._least_violation(u0)
        assert np.max(np.abs(u) / scale) == pytest.approx(np.max(np.abs(want) / scale),
                                                          rel=1e-9)
        np.testing.assert_allclose(lauv.thruster_matrix @ u, lauv.thruster_matrix @ u0,
                                   atol=1e-12)  # the same generalized force


def test_closed_loop_lqr_matches_the_python_loop(lauv, monkeypatch):
    """issue 12's 20 Hz LQR flight of mission 1 on the truth feedback: the compiled loop
    against the Python loop with scipy's integrator. With 50 ms of latency (which the LQR was
    not designed for) the loop is unstable: a 1e-16 difference grows to 1e-2 by step 300, so
    that run is compared over its first 80 steps, where round-off has not grown yet."""
    from geoauv.control.flight import FlightSettings, fly
    from geoauv.runner import plan_mission_ref

    planned = plan_mission_ref("mission1")
    for latency, steps in ((0.0, 1201), (0.05, 80)):
        settings = FlightSettings(control="lqr", latency_s=latency)

        def run(settings=settings):
            return fly(planned, lauv, settings)

        fast, ref = run(), _reference(monkeypatch, run)
        assert fast.states.shape == ref.states.shape == (1201, 13)
        assert np.abs(fast.states[:steps] - ref.states[:steps]).max() <= 1e-9
        assert np.abs(fast.commands[:steps - 1] - ref.commands[:steps - 1]).max() <= 1e-9
        assert np.array_equal(fast.saturated[:steps - 1], ref.saturated[:steps - 1])
        assert np.abs(ref.commands - ref.feedforward).max() > 1e-9  # the feedback acted


def test_closed_loop_pd_matches_the_python_loop(lauv, monkeypatch):
    """The PD flight of mission 1 on the truth feedback with noise, latency and jitter: the
    compiled loop against the Python loop with scipy's integrator (the same control law,
    :func:`geoauv.core.laws.pd_force`, and the same draws); over the first 80 steps."""
    from geoauv.control.flight import FlightSettings, fly
    from geoauv.runner import plan_mission_ref

    planned = plan_mission_ref("mission1")
    settings = FlightSettings(control="pd", noise=(0.01, 0.5), latency_s=0.02, jitter_s=0.03,
                              seed=3)

    def run():
        return fly(planned, lauv, settings)

    fast, ref = run(), _reference(monkeypatch, run)
    assert np.abs(fast.states[:80] - ref.states[:80]).max() <= 1e-9
    assert np.abs(fast.commands[:79] - ref.commands[:79]).max() <= 1e-9
    assert np.abs(ref.commands - ref.feedforward).max() > 1e-6  # the feedback acted


def test_compiled_loop_runs_its_own_source(lauv):
    """geoauv.core.loop.fly and the same function run by Python (``py_func``, the kernels it
    calls compiled): the same flight, an LQR with the disturbance observer on a vehicle
    whose buoyancy differs from the model's, to round-off."""
    from dataclasses import replace

    from geoauv.control import flight
    from geoauv.runner import plan_mission_ref

    planned = plan_mission_ref("mission1")
    truth = replace(lauv, buoyancy=lauv.buoyancy * 1.01)
    tracker = flight.Tracker(planned, flight.FlightSettings())
    result = flight.fly(planned, truth, tracker.settings, tracker)
    states, commands, status = _py_loop(planned, tracker, truth, tracker.settings,
                                        np.zeros((0, 7)))
    assert status == 0
    assert np.abs(states - result.states).max() <= 1e-12
    assert np.abs(commands - result.commands).max() <= 1e-12
    assert np.abs(tracker.disturbance_models().gain - 1.0) == 0.0  # the observer was on


def test_quantised_flight_matches_the_python_loop(lauv, monkeypatch):
    """Whole NXT powers by error diffusion (issue 12's --quantize) in the compiled loop and
    in the Python loop with scipy's integrator: the same powers at every step of an LQR
    flight of mission 1, and states within 1e-9 over its first 80 steps."""
    from geoauv.control.flight import FlightSettings, fly
    from geoauv.runner import plan_mission_ref

    planned = plan_mission_ref("mission1")
    settings = FlightSettings(quantize=True)

    def run():
        return fly(planned, lauv, settings)

    fast, ref = run(), _reference(monkeypatch, run)
    assert fast.powers is not None and fast.powers.dtype.kind == "i"
    assert np.array_equal(fast.powers[:79], ref.powers[:79])
    assert np.abs(fast.states[:80] - ref.states[:80]).max() <= 1e-9
    assert np.abs(fast.commands[:79] - ref.commands[:79]).max() <= 1e-12
    assert np.unique(fast.powers).size > 10  # the powers moved


@pytest.mark.parametrize("control, imu, latency, jitter, quantize", [
    ("lqr", "gyro1", 0.03, 0.02, True), ("pd", "imu3", 0.0, 0.0, False)])
def test_onboard_flight_matches_the_python_loop(lauv, monkeypatch, control, imu, latency,
                                                jitter, quantize):
    """Onboard feedback (the sensors, the estimator and for LQR the Kalman filter) in the
    compiled loop against the Python loop with scipy's integrator, on the same draws of the
    sensors' noise (:func:`geoauv.control.flight._sensor_draws`). Their 0.1 deg/s, whole
    count and 20 Pa rounding turns a 1e-13 difference into a whole resolution step once a
    reading falls on a rounding boundary (after some 200 steps of mission 1 here), so the two
    are compared over the first 150 steps."""
    from geoauv.control.flight import FlightSettings, fly
    from geoauv.runner import plan_mission_ref

    planned = plan_mission_ref("mission1")
    settings = FlightSettings(control=control, feedback="onboard", imu=imu, latency_s=latency,
                              jitter_s=jitter, quantize=quantize, seed=2)

    def run():
        return fly(planned, lauv, settings)

    fast, ref = run(), _reference(monkeypatch, run)
    assert fast.states.shape == ref.states.shape
    assert np.abs(fast.states[:150] - ref.states[:150]).max() <= 1e-9
    assert np.abs(fast.commands[:149] - ref.commands[:149]).max() <= 1e-9
    still = fly(planned, lauv, FlightSettings(control=control, feedback="truth"))
    assert np.abs(fast.commands[:149] - still.commands[:149]).max() > 1e-3  # sensors seen


def test_the_filters_learnt_inertia_flies_alike_in_both_loops(monkeypatch, tmp_path):
    """``learn_inertia`` (the Kalman filter learns roll's and pitch's responsiveness c and
    drag share s) in the compiled loop against the Python loop: gyro1 at 30 ms with 20 ms
    of jitter, quantised, issue 28's LQR scales, a 0.5 m surge in 12 s planned on lauv and
    flown on lauv-as-built. The same states and commands throughout (to 1e-9), and by the
    end the filter's pitch c has left the model's 0 for the vehicle's side (its pitch
    inertia a tenth of the model's: c = 8.88 by the identification; above 2 here). The
    summary's ``filter`` entry holds roll's and pitch's c, the observer's c of those axes
    are the same numbers, and without the option there is no such entry."""
    from geoauv.control.flight import FlightSettings, fly
    from geoauv.control.lqr import Weights
    from geoauv.runner import plan_mission_ref
    from geoauv.vehicle import Vehicle

    mission = tmp_path / "short.toml"
    mission.write_text('[mission]\nname = "short"\nvehicle = "lauv"\n'
                       'reparameterization = "cubic"\n[start]\nposition_m = [0.0, 0.0, 1.0]\n'
                       'euler_deg = [0.0, 0.0, 0.0]\n[[segment]]\nname = "surge"\n'
                       'motion = "surge"\namount = 0.5\nduration_s = 12.0\n')
    planned = plan_mission_ref(str(mission))
    truth = Vehicle.load("lauv-as-built")
    settings = FlightSettings(feedback="onboard", imu="gyro1", latency_s=0.03, jitter_s=0.02,
                              quantize=True, seed=2, predict=True, learn_inertia=True,
                              weights=Weights(0.005, 2, 0.05, 20, 0.3, 10))
    fast = fly(planned, truth, settings)
    ref = _reference(monkeypatch, lambda: fly(planned, truth, settings))
    assert np.abs(fast.states - ref.states).max() <= 1e-9
    assert np.abs(fast.commands - ref.commands).max() <= 1e-9
    for flown in (fast, ref):
        learnt = flown.learnt["filter"]
        assert learnt["axes"] == [3, 4]
        assert learnt["excess"] == flown.learnt["excess"][3:5]
        assert learnt["excess"][1] > 2.0
    plain = fly(planned, truth, FlightSettings(**{**settings.__dict__, "learn_inertia": False}))
    assert "filter" not in plain.learnt


def test_predrawn_sensor_noise_is_the_generators_stream():
    """The onboard sensors read the same numbers from draws made before the flight (one row
    of seven a sample) as from the generator sample by sample (3 gyro, 3 accelerometer,
    1 pressure): the compiled loop and the station's virtual vehicle share one noise model."""
    from geoauv.sensing.onboard import OnboardSensors, SensorErrors

    errors = SensorErrors()
    state = np.r_[0.0, 0.0, 2.0, 0.9, 0.1, 0.3, 0.2, 0.1, 0.0, 0.05, 0.02, -0.03, 0.2]
    state[3:7] /= np.linalg.norm(state[3:7])
    live = OnboardSensors("imu3", errors.model(np.random.default_rng(5)), 0.3, errors)
    drawn = OnboardSensors("imu3", errors.model(None), 0.3, errors,
                           np.random.default_rng(5).standard_normal((600, 7)))
    for j in range(600):
        for sensors in (live, drawn):
            sensors.update(j / 100.0 - 5.0, state, np.r_[0.01, 0.0, -0.02])
    assert live.calibrated and drawn.calibrated
    for a, b in zip(live.measurement(), drawn.measurement(), strict=True):
        assert np.array_equal(a, b)
    assert np.array_equal(live.force, drawn.force)
    quiet_errors = SensorErrors(gyro_noise_deg_s=0.0)
    quiet = OnboardSensors("imu3", quiet_errors.model(None), 0.3, quiet_errors,
                           np.random.default_rng(5).standard_normal((600, 7)))
    for j in range(600):
        quiet.update(j / 100.0 - 5.0, state, np.r_[0.01, 0.0, -0.02])
    assert np.abs(quiet.measurement()[2] - live.measurement()[2]).max() > 1e-3  # drawn noise


def test_latency_predictor_flies_as_the_python_loop(lauv, monkeypatch):
    """LQR with the latency predictor (30 ms, 20 ms jitter), truth feedback: the compiled
    loop against the Python loop with scipy's integrator over the first 150 steps, none at a
    thrust limit (there scipy's linear program and the exact least violation may pick
    different optima); and the predictor acts (the commands differ from those without it)."""
    from geoauv.control.flight import FlightSettings, fly
    from geoauv.runner import plan_mission_ref

    planned = plan_mission_ref("mission1")
    settings = FlightSettings(latency_s=0.03, jitter_s=0.02, predict=True, seed=1)

    def run():
        return fly(planned, lauv, settings)

    fast, ref = run(), _reference(monkeypatch, run)
    assert not fast.saturated[:149].any()
    assert np.abs(fast.states[:150] - ref.states[:150]).max() <= 1e-9
    assert np.abs(fast.commands[:149] - ref.commands[:149]).max() <= 1e-9
    plain = fly(planned, lauv, FlightSettings(latency_s=0.03, jitter_s=0.02, seed=1))
    assert np.abs(plain.commands[:149] - fast.commands[:149]).max() > 1e-4


def test_compiled_onboard_loop_runs_its_own_source(lauv):
    """Onboard feedback: geoauv.core.loop.fly and the same function run by Python
    (``py_func``, the kernels it calls compiled) on the same draws, LQR with the Kalman
    filter and the disturbance observer on the three-axis IMU: the same flight to round-off
    (with the flight's tolerance, atol = rtol * 1e-3, the two were identical on mission 1;
    with atol 1e-12 instead the truth's integration alone drifted 1e-9 apart)."""
    from geoauv.control import flight
    from geoauv.runner import plan_mission_ref

    planned = plan_mission_ref("mission1")
    settings = flight.FlightSettings(feedback="onboard", imu="imu3", seed=4)
    tracker = flight.Tracker(planned, settings)
    result = flight.fly(planned, lauv, settings, tracker)
    draws = flight._sensor_draws(settings, tracker.steps * 5 + 1)
    states, commands, status = _py_loop(planned, tracker, lauv, settings, draws)
    assert status == 0
    assert np.abs(states[:100] - result.states[:100]).max() <= 1e-12
    assert np.abs(states - result.states).max() <= 1e-8
    assert np.abs(commands - result.commands).max() <= 1e-8
    assert result.learnt["axes"] == [3, 4, 5]  # the observer on the gyros' axes


def test_the_kernels_gravity_is_the_vehicles():
    """core/ may not import geoauv.vehicle, so core.onboard repeats standard gravity: the two
    must be the one value (9.80665 m/s^2, the CGPM's standard acceleration of gravity)."""
    from geoauv.core.onboard import GRAVITY
    from geoauv.vehicle import GRAVITY as VEHICLE_GRAVITY

    assert GRAVITY == VEHICLE_GRAVITY == 9.80665


def _py_loop(planned, tracker, truth, settings, draws):
    """``core.loop.fly`` run by Python (``py_func``) from the plan's start at 5 samples a
    step, as ``control.flight.fly`` sets it up: (states, commands, status)."""
    from geoauv.control import flight
    from geoauv.core import laws, loop
    from geoauv.core.forcing import held

    start = planned.plan.motions[0].start
    y = np.concatenate((start[:3, 3], se3.matrix_to_quat(start[:3, :3]), np.zeros(6)))
    low, high = truth.thrust_limits
    args = (y, loop.Schedule(tracker.t, tracker.dt, 5, np.zeros(tracker.steps)),
            loop.Feedback(*tracker.feedback_plan, np.zeros((0, 6)), 0,
                          flight._onboard(tracker, settings, y, draws)),
            loop.Truth(of_vehicle(truth), truth.thruster_matrix, low, high, held(np.zeros(6)),
                       curves(truth.thrusters)),
            tracker.controller, tracker.disturbance_models(), laws.disturbance_state(),
            flight.flight_tolerance(settings.rtol, settings.feedback == "onboard"))
    states, commands, _, _, _, status = loop.fly.py_func(*args)
    return states, commands, status


def test_the_scalar_small_matrix_kernels_match_numpy_and_scipy(rng):
    """The BLAS-free kernels of the onboard loop: lie.product against numpy's @ (3x3, 4x4,
    3x4), lie.rotation_exp against scipy's expm of [w]x, lie.euler_matrix against the
    product Rz Ry Rx of the three rotations, and kalman.spd_solve (Cholesky) against
    numpy.linalg.solve on random symmetric positive-definite systems of 1 to 7 rows."""
    from scipy.linalg import expm

    from geoauv.core import kalman, lie

    for shape in ((3, 3, 3), (4, 4, 4), (3, 4, 2)):
        a, b = rng.normal(size=shape[:2]), rng.normal(size=shape[1:])
        np.testing.assert_allclose(lie.product(a, b), a @ b, rtol=0, atol=1e-14)
    for _ in range(5):
        w = rng.normal(size=3) * rng.uniform(1e-6, 3.0)
        np.testing.assert_allclose(lie.rotation_exp(w), expm(lie.hat3(w)), rtol=0, atol=1e-13)
        phi, theta, psi = rng.uniform(-3.0, 3.0, size=3)
        np.testing.assert_allclose(lie.euler_matrix(phi, theta, psi),
                                   se3.rot_z(psi) @ se3.rot_y(theta) @ se3.rot_x(phi),
                                   rtol=0, atol=1e-15)
    for n in range(1, 8):
        m = rng.normal(size=(n, n))
        s = m @ m.T + n * np.eye(n)
        b = rng.normal(size=(n, 12))
        x = b.copy()
        kalman.spd_solve(s, x)
        np.testing.assert_allclose(x, np.linalg.solve(s, b), rtol=1e-12, atol=1e-14)


def test_a_kink_at_the_steps_very_end_is_located() -> None:
    """A twist component that ends the step just past zero (its interpolant 1 - x reaches 0
    only at the step's end, x = 1): the kink is that component at the step's end (its branch
    must flip), not 'none', which left it on the wrong branch (drag pushing it away from 0)."""
    from geoauv.core.integrator import _kink

    n, c = 13, 7 + 4  # pitch rate
    f_poly, y_old, y = np.zeros((7, n)), np.zeros(n), np.zeros(n)
    y_old[c], y[c] = 1.0, -1e-300  # interpolant y_old + (y - y_old) x = 1 - x by hand
    f_poly[0, c] = y[c] - y_old[c]
    branch = np.ones(6)
    t_kink, j = _kink(2.0, 2.5, 0.5, f_poly, y_old, y, branch)
    assert (t_kink, j) == (2.5, 4)


def test_the_references_kink_at_the_steps_very_end_is_located() -> None:
    """The same case in scipy's stepping (simulate._first_kink): an interpolant that ends the
    step on the branch while the step's end state is past zero is a kink at the end."""
    from geoauv.simulate import _first_kink

    class Dense:  # the pitch rate 1 - (t - 2) / 0.5 on [2, 2.5], by hand; the rest 0
        t_min, t_max = 2.0, 2.5

        def __call__(self, t):
            out = np.zeros(13)
            out[11] = 1.0 - (t - 2.0) / 0.5
            return out

    y = np.zeros(13)
    y[11] = -1e-300
    assert _first_kink(Dense(), y, np.ones(6)) == (2.5, 4)


def test_a_step_that_starts_on_the_zero_it_turns_back_from_kinks_at_its_start() -> None:
    """A component located at a zero (its branch just flipped, its value there a rounding of
    the old sign) that turns back: the step's interpolant is off the new branch from its start
    to its end, -1e-17 - (t - 2). Its kink is the step's start (the branch flips back), in
    the compiled bisection and in scipy's stepping alike; scipy's brentq had no sign change
    there and stopped the reference flight with a ValueError."""
    from geoauv.core.integrator import _kink
    from geoauv.simulate import _first_kink

    n, c = 13, 7 + 4
    f_poly, y_old, y = np.zeros((7, n)), np.zeros(n), np.zeros(n)
    y_old[c], y[c] = -1e-17, -1e-17 - 0.5  # the interpolant y_old + (y - y_old) x
    f_poly[0, c] = y[c] - y_old[c]
    t_kink, j = _kink(2.0, 2.5, 0.5, f_poly, y_old, y, np.ones(6))
    assert j == 4 and 2.0 <= t_kink <= 2.0 + 1e-15

    class Dense:
        t_min, t_max = 2.0, 2.5

        def __call__(self, t):
            out = np.zeros(13)
            out[11] = -1e-17 - (t - 2.0)
            return out

    assert _first_kink(Dense(), y, np.ones(6)) == (2.0, 4)
