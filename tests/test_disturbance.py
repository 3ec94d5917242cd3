"""The LQR's disturbance observer and the accelerometer's own-acceleration correction
(geoauv.control.disturbance, geoauv.control.observer; docs/control.md).

Expected values are by hand (a double integrator, the weights of an interval, an
accelerometer on a level vehicle) or from a second method (scipy's solve_ivp of the linear
error dynamics)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

from geoauv import se3
from geoauv.control.disturbance import (
    DisturbanceObserver,
    interval_correction,
    velocity_response_inverse,
)
from geoauv.control.flight import FlightSettings, Tracker, fly
from geoauv.control.linearize import error_jacobians
from geoauv.control.lqr import linear_models
from geoauv.control.observer import ErrorObserver, own_acceleration
from geoauv.core import laws
from geoauv.core.laws import disturbance_state
from geoauv.errors import InputError
from geoauv.vehicle import GRAVITY
from tests.test_core import _reference
from tests.test_truth_actuators import planned  # noqa: F401  (the short mission fixture)

DT = 0.05


def _double_integrator(steps: int, n: int = 2) -> tuple[np.ndarray, ...]:
    """Ad, Bd, G^-1 of eta_dot = delta, delta_dot = (thrust per axis) + d, by hand:
    Ad = [[I, dt I], [0, I]], Gd = [[dt^2/2 I], [dt I]] so G^-1 = I / dt; Bd: thruster j
    pushes axis j with 1 m/s^2 per N."""
    ad = np.eye(12)
    ad[:6, 6:] = DT * np.eye(6)
    bd = np.zeros((12, n))
    for j in range(n):
        bd[j, j], bd[6 + j, j] = 0.5 * DT * DT, DT
    inverse = np.eye(6) / DT
    return (np.repeat(ad[None], steps, 0), np.repeat(bd[None], steps, 0),
            np.repeat(inverse[None], steps, 0))


def test_interval_correction_weighs_the_steps_the_interval_spans():
    """Feedback 0.25 step late: the interval [t_1 - L, t_2 - L] is 1/4 under step 0's
    correction and 3/4 under step 1's."""
    rows = np.array([[1.0, 0.0], [0.0, 2.0], [4.0, 4.0]])
    assert interval_correction(rows, 2, 0.0) == pytest.approx([0.0, 2.0])
    assert interval_correction(rows, 2, 0.25) == pytest.approx([0.25, 1.5])
    assert interval_correction(rows, 3, 1.0) == pytest.approx([0.0, 2.0])
    assert interval_correction(rows, 1, 0.25) is None  # reaches before the first step
    assert interval_correction(rows, 0, 0.0) is None
    rows[1] = np.nan  # step 1 was never sent (a slow link)
    assert interval_correction(rows, 2, 0.0) is None


def test_the_expected_correction_averages_the_commands_arrival():
    """Commands arriving a uniform [0, J) late: the interval's weights are the lag's hat
    weights (by hand: lag s puts 1 - s on step k - 1 and s on k - 2 for s in [0, 1], 2 - s
    on k - 2 and s - 1 on k - 3 for s in [1, 2]) averaged over s in [L, L + J]:
    L = 0.6, J = 0.4: the mean lag 0.8 (0.2 / 0.8); L = 0.8, J = 0.4 straddles a step,
    (1 / 0.4) of the integrals: 0.05 on k - 1, 0.9 on k - 2, 0.05 on k - 3; J = 2 (capped
    at a step: half the arrivals a whole step late): 0.25 / 0.75. A second method: the
    mean of the shares over independently drawn arrivals, each command held from its
    arrival to the next's."""
    rows = np.array([[1.0, 0.0], [0.0, 2.0], [4.0, 4.0], [8.0, 0.0]])
    assert interval_correction(rows, 3, 0.6, 0.4) == pytest.approx(
        0.2 * rows[2] + 0.8 * rows[1], abs=1e-12)
    assert interval_correction(rows, 4, 0.8, 0.4) == pytest.approx(
        0.05 * rows[3] + 0.9 * rows[2] + 0.05 * rows[1], abs=1e-12)
    assert interval_correction(rows, 3, 0.0, 2.0) == pytest.approx(
        0.25 * rows[2] + 0.75 * rows[1], abs=1e-12)
    assert interval_correction(rows, 2, 0.8, 0.4) is None  # reaches before the first step
    rng = np.random.default_rng(1)
    draws = 200_000
    arrive = np.arange(5)[None, :] + np.minimum(0.4 * rng.random((draws, 5)), 1.0)
    start, end = 4 - 1 - 0.8, 4 - 0.8  # the interval seen at k = 4, lag 0.8 steps
    shares = (np.clip(arrive[:, 1:], start, end) - np.clip(arrive[:, :-1], start, end))
    assert shares.mean(axis=0) @ rows == pytest.approx(
        interval_correction(rows, 4, 0.8, 0.4), abs=5e-3)


def _jittered_responsiveness(jitter_known: bool, latency: float, steps: int = 3000,
                             excess: float = 9.0) -> float:
    """The mean c learnt over steps 300.. on a double integrator (model: 1 m/s^2 per N; the
    vehicle 1 + ``excess`` times that, plus 0.4 m/s^2) whose white-noise corrections
    arrive a uniform [0, 0.02 s) late, each held until the next arrives, its velocity
    seen ``latency`` s old; exact velocities: (1 + c) (the integral of the thrust) + d t."""
    jitter = 0.02
    rng = np.random.default_rng(0)
    ad, bd, inverse = _double_integrator(steps)
    obs = DisturbanceObserver((ad, bd), inverse, axes=(0,), gain=1.0,
                              jitter_steps=jitter / DT if jitter_known else 0.0)
    u = np.zeros((steps, 2))
    u[:, 0] = rng.normal(0.0, 1.0, steps)
    arrive = DT * np.arange(steps) + jitter * rng.random(steps)
    until = np.append(arrive[1:], np.inf)
    learnt = []
    for k in range(1, steps):
        seen = k * DT - latency
        e = np.zeros(12)
        held = np.clip(np.minimum(until, seen) - np.maximum(arrive, 0.0), 0.0, None)
        e[6] = (1.0 + excess) * float(u[:, 0] @ held) + 0.4 * seen
        obs.update(k, e, interval_correction(u, k, latency / DT,
                                             jitter / DT if jitter_known else 0.0))
        learnt.append(obs.excess[0])
    return float(np.mean(learnt[300:]))


@pytest.mark.parametrize("latency", [0.0, 0.03, 0.05])
def test_the_learnt_responsiveness_is_unbiased_by_latency_and_jitter(latency):
    """A vehicle ten times as responsive as the model (c = 9) behind 0, 30 and 50 ms of
    latency and 20 ms of jitter: compared with the expected correction of its interval the
    observer learns c = 9 (to 0.25: the jitter's residual, about 0.45 step to step, over
    ~50 independent windows); compared with the correction at the latency alone it would
    learn about 6 at 0 and 50 ms and 11 at 30 ms (the bias issue 28's table showed)."""
    assert _jittered_responsiveness(True, latency) == pytest.approx(9.0, abs=0.25)
    assert abs(_jittered_responsiveness(False, latency) - 9.0) > 1.5


def test_observer_finds_a_constant_acceleration_of_a_double_integrator():
    """A yaw acceleration of 0.7 rad/s^2 the model lacks: with gain 1 the estimate is exact
    after one step; with gain 0.5 it is 0.7 (1 - 0.5^n) after n steps; the axes not
    estimated stay 0; du is accounted for (the thrust the observer knows of is not a
    disturbance)."""
    ad, bd, inverse = _double_integrator(20)
    true_d = np.zeros(6)
    true_d[5], true_d[0] = 0.7, 0.3  # surge 0.3 m/s^2 too, on an axis not estimated
    g = np.vstack((0.5 * DT * DT * np.eye(6), DT * np.eye(6)))
    for gain in (1.0, 0.5):
        obs = DisturbanceObserver((ad, bd), inverse, axes=(5,), gain=gain)
        e = np.zeros(12)
        du = np.array([0.2, -0.1])
        obs.update(0, e, None)
        for k in range(1, 6):
            e = ad[0] @ e + bd[0] @ du + g @ true_d
            d = obs.update(k, e, du)
            assert d[5] == pytest.approx(0.7 * (1 - (1 - gain) ** k), rel=1e-9)
            assert d[0] == 0.0 and np.all(d[1:5] == 0.0)


def test_observer_learns_a_vehicle_ten_times_as_responsive_as_the_model():
    """The vehicle turns each newton of correction into 10 x the model's acceleration (a
    model ten times too heavy) and has a constant 0.4 m/s^2 the model lacks, so per step
    r = 0.4 + 9 x. The changes from step to step give dr = 9 dx (the disturbance drops
    out); c is their least squares with forgetting lambda and the prior c = 0 of variance
    P0, in batch form c = 9 S / (lambda^n / P0 + S), S = sum lambda^(n-i) dx_i^2 (about 9
    after 200 steps); then d = r - c x, and the acceleration to cancel is
    d (1 + c) / ((1 + c)^2 + V), about d / (1 + c): the force the vehicle turns into about
    -0.4. V, the variance of c, is the batch spread 1 / (lambda^n / P0 + S) times the
    forgotten mean of the innovations err_i^2 / den_i, err_i = (9 - c_{i-1}) dx_i (no
    noise: all of it is c's error), den_i = lambda + P_{i-1} dx_i^2, c_{i-1} and P_{i-1} the
    batch values of the steps before. Taking all of r for d instead would have read
    0.4 + 9 x."""
    from geoauv.core.laws import EXCESS_FORGETTING as lam
    from geoauv.core.laws import EXCESS_PRIOR as p0

    ad, bd, inverse = _double_integrator(300)
    obs = DisturbanceObserver((ad, bd), inverse, axes=(0,), gain=1.0)
    true_d = np.zeros(6)
    true_d[0] = 0.4
    g = np.vstack((0.5 * DT * DT * np.eye(6), DT * np.eye(6)))
    e = np.zeros(12)
    obs.update(0, e, None)
    xs = []
    for k in range(1, 201):
        du = np.array([0.5 if k % 2 else -0.3, 0.0])
        xs.append(du[0])  # x = G^-1 (Bd du)_delta = du (1 m/s^2 per N, by hand)
        e = ad[0] @ e + 10.0 * (bd[0] @ du) + g @ true_d
        cancel = obs.update(k, e, du)
    dx = np.diff(xs)
    weights = lam ** np.arange(dx.size - 1, -1, -1)
    s = float(np.sum(weights * dx * dx))
    c = 9.0 * s / (lam**dx.size / p0 + s)
    assert obs.excess[0] == pytest.approx(c, rel=1e-9)
    assert c == pytest.approx(9.0, rel=2e-3)
    d = 0.4 + 9.0 * xs[-1] - c * xs[-1]
    assert obs.estimate[0] == pytest.approx(d, rel=1e-9)
    info = lam ** np.arange(dx.size + 1) / p0  # lambda^i / P0 before step i + 1 ...
    for i in range(dx.size):  # ... plus the forgotten sum of dx^2 so far
        info[i + 1:] += lam ** np.arange(dx.size - i) * dx[i] ** 2
    before_c = 9.0 * (1.0 - lam ** np.arange(dx.size + 1) / p0 / info)
    err = (9.0 - before_c[:-1]) * dx
    den = lam + dx * dx / info[:-1]
    noise = np.sum(weights * err * err / den) / np.sum(weights)
    doubt = noise / info[-1]
    assert obs.state.doubt[0] == pytest.approx(doubt, rel=1e-9)
    assert cancel[0] == pytest.approx(d * (1.0 + c) / ((1.0 + c) ** 2 + doubt), rel=1e-9)
    assert cancel[0] == pytest.approx(d / (1.0 + c), rel=1e-5)  # c is sure by then
    assert (1.0 + 9.0) * cancel[0] == pytest.approx(0.4, rel=5e-3)  # what the vehicle makes of it
    assert np.all(obs.excess[1:] == 0.0)


def test_observer_holds_its_estimate_over_missed_steps():
    """A step missed (k jumps by 2) or an unknown correction leaves d unchanged."""
    ad, bd, inverse = _double_integrator(10)
    obs = DisturbanceObserver((ad, bd), inverse, axes=tuple(range(6)), gain=1.0)
    obs.update(0, np.zeros(12), None)
    e1 = np.zeros(12)
    e1[6] = 0.01  # surge rate 0.01 m/s after one step: 0.2 m/s^2
    assert obs.update(1, e1, np.zeros(2))[0] == pytest.approx(0.2)
    assert obs.update(3, np.ones(12), np.zeros(2))[0] == pytest.approx(0.2)
    assert obs.update(4, np.zeros(12), None)[0] == pytest.approx(0.2)


def test_acceleration_response_matches_an_integration_of_the_error_dynamics(lauv):
    """Gd of linear_models against scipy: the error e' = A e + [0; a] from e = 0 over one
    step at a turning, pitched plan point, for a unit acceleration on each axis."""
    rot = se3.euler_to_matrix(np.radians([5.0, 20.0, 30.0]))
    xi = np.array([0.1, 0.0, 0.02, 0.0, 0.05, 0.16])
    _, _, gd = linear_models(lauv, rot[None], xi[None], DT)
    a, _ = error_jacobians(lauv, rot, xi)
    for axis in range(6):
        unit = np.zeros(12)
        unit[6 + axis] = 1.0
        sol = solve_ivp(lambda _t, e, f=unit: a @ e + f, (0.0, DT), np.zeros(12), rtol=1e-12,
                        atol=1e-15)
        assert gd[0][:, axis] == pytest.approx(sol.y[:, -1], rel=1e-7, abs=1e-13)
    assert velocity_response_inverse(gd)[0] @ gd[0][6:] == pytest.approx(np.eye(6), abs=1e-9)


def test_own_acceleration_of_a_vehicle_at_rest_level(lauv):
    """At rest, level: a = M^-1 (T u + (W - B) e3)_linear by hand -- the heave thrusters'
    -sum(u1..u4) and the net weight on heave, the horizontal thrusters' -(u5 + u6) on surge
    (the LAUV's thruster matrix, section 4.2)."""
    u = np.array([0.1, 0.2, 0.3, 0.4, 0.5, -0.2])
    pose = se3.pose_matrix([0.0, 0.0, 1.0], np.eye(3))
    a = own_acceleration(lauv, lauv.thruster_matrix, u, pose, np.zeros(6))
    m1, m2, m3 = np.diag(lauv.metric)[:3]
    assert a == pytest.approx([-(0.5 - 0.2) / m1, 0.0,
                               (-(0.1 + 0.2 + 0.3 + 0.4) + lauv.weight - lauv.buoyancy) / m3],
                              abs=1e-12)


def test_the_filter_does_not_read_a_surge_acceleration_as_pitch(lauv):
    """Level, surging ahead at 0.1 m/s^2: the accelerometer reads f = (0.1, 0, -g). Taken
    as gravity it is a pitch of atan(0.1 / g) = 0.58 deg; less the acceleration the model
    expects, none."""
    steps = 5
    a_all, b_all, _ = linear_models(lauv, np.repeat(np.eye(3)[None], steps, 0),
                                    np.zeros((steps, 6)), DT)
    plan_pose = se3.pose_matrix([0, 0, 1.0], np.eye(3))
    force = np.array([0.1, 0.0, -GRAVITY])
    pitches = []
    for acceleration in (None, np.array([0.1, 0.0, 0.0])):
        obs = ErrorObserver(a_all, b_all, "gyro1", DT)
        for k in range(steps):
            e = obs.correct(plan_pose, np.zeros(6), 1.0, np.zeros(3), force, acceleration)
            obs.predict(k, np.zeros(6), None, np.zeros(3))
        pitches.append(math.degrees(e[4]))
    tilt = math.degrees(math.atan(0.1 / GRAVITY))
    assert abs(pitches[0]) > 0.5 * tilt  # drawn toward the false tilt
    assert abs(pitches[1]) < 1e-9


def test_the_observer_removes_the_standing_error_of_a_buoyancy_the_model_lacks(planned):  # noqa: F811
    """Buoyancy + 1 % on the short surge: the LQR alone ends with a standing depth error
    (the net force over its depth gain); with the observer the force is cancelled."""
    truth = replace(planned.vehicle, buoyancy=planned.vehicle.buoyancy * 1.01)
    alone = fly(planned, truth, FlightSettings(disturbance_gain=0.0))
    observed = fly(planned, truth, FlightSettings())
    assert alone.final_error["depth_m"] > 5e-4
    assert observed.final_error["depth_m"] < 0.1 * alone.final_error["depth_m"]


def test_compiled_and_python_observers_agree_with_latency(planned, monkeypatch):  # noqa: F811
    """Latency 0.035 s (0.8 of a step at 20 Hz with 100 Hz samples: the interval's weights)
    on a truth with a buoyancy offset: the compiled loop and the Python loop agree."""
    truth = replace(planned.vehicle, buoyancy=planned.vehicle.buoyancy * 1.01)
    settings = FlightSettings(latency_s=0.035)

    def run():
        return fly(planned, truth, settings)

    fast, ref = run(), _reference(monkeypatch, run)
    assert np.abs(fast.states - ref.states).max() <= 1e-9
    assert np.abs(fast.commands - ref.commands).max() <= 1e-9
    off = fly(planned, truth, replace(settings, disturbance_gain=0.0))
    assert np.abs(off.commands - fast.commands).max() > 1e-3  # the observer reached the loop


def test_disturbance_gain_outside_zero_to_one_is_refused():
    for bad in (-0.1, 1.5, math.nan):
        with pytest.raises(InputError, match="disturbance_gain = .*: expected a number in"):
            FlightSettings(disturbance_gain=bad)


def test_the_tracker_estimates_only_the_gyro_axes_onboard(planned):  # noqa: F811
    """Onboard feedback: the one-axis gyro's yaw, or the three-axis IMU's roll, pitch and
    yaw; nothing measures the velocities."""
    one = Tracker(planned, FlightSettings(feedback="onboard"))
    three = Tracker(planned, FlightSettings(feedback="onboard", imu="imu3"))
    truth = Tracker(planned, FlightSettings())
    assert list(one.disturbance.mask) == [0, 0, 0, 0, 0, 1]
    assert list(three.disturbance.mask) == [0, 0, 0, 1, 1, 1]
    assert list(truth.disturbance.mask) == [1] * 6


def test_the_observer_finds_the_tenfold_pitch_response_of_the_as_built_vehicle(
        planned, monkeypatch):  # noqa: F811
    """Planned on lauv.toml (j2 = 0.2213 kg m^2), flown on lauv-as-built (j2 = 0.0224): the
    vehicle answers a pitch torque 0.2213 / 0.0224 = 9.88 times as the model predicts, so
    c = 8.88 by hand. Over the 8 s surge the least squares, which starts from c = 0 and
    forgets, gets within 15 % of it, and the other axes stay near 0 (their metrics differ by
    at most 13 % and translational drag damps the difference further)."""
    from geoauv import Vehicle

    truth = Vehicle.load("lauv-as-built")
    tracker = Tracker(planned, FlightSettings())

    def run():
        return fly(planned, truth, FlightSettings(), tracker)  # the Python loop: its observer

    _reference(monkeypatch, run)
    hand = planned.vehicle.metric[4, 4] / truth.metric[4, 4] - 1.0
    assert hand == pytest.approx(8.88, abs=0.01)
    assert tracker.disturbance.excess[4] == pytest.approx(hand, rel=0.15)
    assert np.all(np.abs(np.delete(tracker.disturbance.excess, 4)) < 0.15)


def test_the_latency_predictor_carries_the_error_by_the_learnt_model():
    """laws.predicted_error by hand: Ad = I, Bd du = b, no drift, G = 0.5 I (so G^-1 = 2 I):
    one whole step gives e + b + (0, G (d + c x)) with x = G^-1 b_delta = 2 b_delta; half a
    step half of that increment; an unknown du (NaN) leaves e as seen."""
    from geoauv.core.laws import Disturbance, disturbance_state, predicted_error

    n = 2
    bd = np.zeros((1, 12, n))
    bd[0, 9, 0], bd[0, 10, 1] = 0.3, -0.2  # du = (1, 1) pushes roll and pitch rates
    obs = Disturbance(np.eye(12)[None].copy(), bd, 2.0 * np.eye(6)[None], np.zeros((1, 12)),
                      np.ones(6), 1.0, np.zeros((1, 6)))
    st = disturbance_state()
    st.estimate[:] = [0, 0, 0.1, 0, 0.05, 0]
    st.excess[:] = [0, 0, 0, 9.0, 0, 0]
    e = np.arange(12) * 0.01
    du = np.ones(n)
    b = bd[0] @ du
    x = 2.0 * b[6:]
    expected = e + b
    expected[6:] += 0.5 * (st.estimate + st.excess * x)
    np.testing.assert_allclose(predicted_error(obs, st, e, 0, du, 1.0), expected, atol=1e-15)
    np.testing.assert_allclose(predicted_error(obs, st, e, 0, du, 0.5), e + 0.5 * (expected - e),
                               atol=1e-15)
    assert np.array_equal(predicted_error(obs, st, e, 0, np.array([np.nan, 1.0]), 1.0), e)


def test_an_axis_not_observed_keeps_the_responsiveness_given():
    """Axis 0 observed (the vehicle answers 10 x there: c learnt toward 9, as above), pitch
    not (the thesis's yaw-only gyro): its c stays exactly what was given (8, as from an
    identification), its d 0; a c given on the observed axis is not used (learnt there).
    The pitch rate feedback is scaled by 1 / sqrt(1 + 8) = 1/3."""
    ad, bd, inverse = _double_integrator(60)
    given = np.array([5.0, 0.0, 0.0, 0.0, 8.0, 0.0])
    obs = DisturbanceObserver((ad, bd), inverse, axes=(0,), gain=1.0, given=given)
    assert obs.excess[0] == 0.0 and obs.excess[4] == 8.0
    e = np.zeros(12)
    obs.update(0, e, None)
    for k in range(1, 51):
        du = np.array([0.5 if k % 2 else -0.3, 0.7])
        e = ad[0] @ e + 10.0 * (bd[0] @ du)
        cancel = obs.update(k, e, du)
    assert obs.excess[0] == pytest.approx(9.0, rel=0.05)
    assert obs.excess[4] == 8.0 and obs.estimate[4] == 0.0 and cancel[4] == 0.0
    assert obs.scale[4] == pytest.approx(1.0 / 3.0, rel=1e-12)


def test_the_rate_scale_keeps_the_designs_damping_ratio():
    """A rotation J th'' = -k_p th - k_d th' designed with J = 1, k_p = 4, k_d = 2 has
    damping ratio k_d / (2 sqrt(k_p J)) = 0.5. On a vehicle that answers 1 + c = 9 times as
    hard (J / 9) with k_p whole and k_d times the observer's scale, the roots of
    (J / 9) s^2 + scale k_d s + k_p (numpy) give the damping ratio -Re s / |s| = 0.5 again;
    the 1 / (1 + c) scaling would leave 0.5 / 3."""
    ad, bd, inverse = _double_integrator(2)
    obs = DisturbanceObserver((ad, bd), inverse, axes=(), gain=1.0,
                              given=np.array([0, 0, 0, 0, 8.0, 0]))

    def damping(scale: float) -> float:
        root = np.roots([1.0 / 9.0, scale * 2.0, 4.0])[0]
        return -root.real / abs(root)

    assert damping(obs.scale[4]) == pytest.approx(0.5, rel=1e-12)
    assert damping(1.0 / 9.0) == pytest.approx(0.5 / 3.0, rel=1e-12)


def test_the_identified_vehicle_gives_the_responsiveness_and_the_filters_model(
        planned):  # noqa: F811
    """lauv.toml's rotational metric (0.0153, 0.2213, 0.0178) against lauv-as-built's
    (0.0122, 0.0224, 0.0190): c = 0.0153 / 0.0122 - 1, 0.2213 / 0.0224 - 1 = 8.88,
    0.0178 / 0.0190 - 1 (typed from the two files). Onboard with the yaw gyro, the observer
    keeps them on every axis but yaw (learnt there, from 0) and the Kalman filter predicts
    with the identified vehicle; refused in one line for truth feedback, where every axis
    is learnt and no filter runs."""
    from geoauv import Vehicle
    from geoauv.control.flight import identified_excess

    model, identified = Vehicle.load("lauv"), Vehicle.load("lauv-as-built")
    c = identified_excess(model, identified)
    assert c[3:] == pytest.approx((0.0153 / 0.0122 - 1, 0.2213 / 0.0224 - 1,
                                   0.0178 / 0.0190 - 1), rel=1e-9)
    tracker = Tracker(planned, FlightSettings(feedback="onboard", identified=identified))
    assert list(tracker.disturbance.excess) == pytest.approx([*c[:5], 0.0], rel=1e-12)
    assert tracker.estimator is identified
    with pytest.raises(InputError, match="identified") as refused:
        FlightSettings(identified=identified)
    assert "onboard" in str(refused.value)


def test_the_feedforward_is_the_identified_vehicles_inverse_dynamics():
    """Mission 3's turn is a pure yaw rotation (twist (0, 0, 0, 0, 0, r)): Coriolis and
    restoring forces have no yaw part, so eq. (2.2) leaves the yaw torque j r' + D r |r|.
    With lauv-as-built identified the feedforward's yaw torque (T u_ff at the step's middle)
    is its j = 0.0190, D = 0.0024 (typed from lauv-as-built.toml); without, lauv's 0.0178
    and 8. r and r' from the plan by central differences."""
    from geoauv import Vehicle
    from geoauv.mission import load_mission
    from geoauv.runner import plan_mission

    mission3 = plan_mission(load_mission("mission3"))
    onboard = FlightSettings(feedback="onboard")
    identified = Tracker(mission3, replace(onboard, identified=Vehicle.load("lauv-as-built")))
    nominal = Tracker(mission3, onboard)
    matrix, h = identified.allocator.matrix, 1e-4
    turning = [k for k in range(identified.steps)
               if abs(mission3.plan.body_velocity(identified.t[k] + 0.025)[5]) > 0.05]
    assert len(turning) > 100  # the turn, 20-45 s
    for k in turning:
        mid = identified.t[k] + 0.5 * identified.dt
        r = mission3.plan.body_velocity(mid)[5]
        r_dot = (mission3.plan.body_velocity(mid + h)[5]
                 - mission3.plan.body_velocity(mid - h)[5]) / (2 * h)
        assert (matrix @ identified.feedforward[k])[5] == pytest.approx(
            0.0190 * r_dot + 0.0024 * r * abs(r), abs=1e-6)
        assert (matrix @ nominal.feedforward[k])[5] == pytest.approx(
            0.0178 * r_dot + 8.0 * r * abs(r), abs=1e-6)


def test_an_identification_keeps_the_planned_vehicles_thrusters(planned):  # noqa: F811
    """An identification finds masses and drags, not thrusters: the BlueROV2 (8 thrusters)
    as the LAUV's identification is refused in one line naming the field, while a vehicle
    whose T differs by 0.01 in one entry is refused with that difference."""
    from geoauv import Vehicle

    onboard = FlightSettings(feedback="onboard", identified=Vehicle.load("bluerov2-heavy"))
    with pytest.raises(InputError, match="identified") as refused:
        Tracker(planned, onboard)
    assert "expected an identification of lauv" in str(refused.value)
    assert "\n" not in str(refused.value)
    built = Vehicle.load("lauv-as-built")
    moved = replace(built.thrusters[0], position=tuple(np.add(built.thrusters[0].position,
                                                              (0.0, 0.01, 0.0))))
    shifted = replace(built, thrusters=(moved, *built.thrusters[1:]))
    with pytest.raises(InputError, match="differing by 0.01"):
        Tracker(planned, replace(onboard, identified=shifted))


def test_the_predictor_reaches_no_further_than_the_latency_and_one_step(
        planned, monkeypatch):  # noqa: F811
    """mission fly bridges a telemetry gap (up to 0.5 s, then it stops the flight) with the
    last estimate; the predictor carries an estimate seen L = 0.4 s ago over at most the
    stated latency 0.03 s and one 0.05 s step: 0.6 + 1 = 1.6 steps, not 8. An estimate as old
    as the latency is carried over its 0.6 steps."""
    from geoauv.core import laws

    reaches = []
    kernel = laws.predicted_error

    def recorded(obs, st, e, j, du, fraction):
        reaches.append(fraction)
        return kernel(obs, st, e, j, du, fraction)

    monkeypatch.setattr(laws, "predicted_error", recorded)
    tracker = Tracker(planned, FlightSettings(latency_s=0.03, predict=True))
    plan = tracker.plan
    for k in range(11):  # steps 0..9 seen 0.03 s late (from t = 0), step 10 0.4 s late
        seen = max(0.0, tracker.t[k] - (0.4 if k == 10 else 0.03))
        tracker.command(k, seen, plan.pose(seen), plan.body_velocity(seen))
    assert tracker.t[10] - 0.4 == pytest.approx(0.1)  # 8 steps before step 10
    assert reaches == pytest.approx([0.6] * 9 + [1.6], rel=1e-9)  # step 0 predicts nothing


def test_the_lagged_thrust_is_the_commands_share_of_the_readings_interval():
    """core.laws.lagged_thrust by hand: behind a latency of 0.6 step the readings of steps
    k - 1 and k span [t_{k-1} - 0.6 dt, t_k - 0.6 dt], 0.6 of it under step k - 2's command
    and 0.4 under step k - 1's: with feedforward rows 1, 2, 3 N and corrections 0.1, 0.2,
    0.3 N, at k = 3 the thrust is 0.6 (2 + 0.2) + 0.4 (3 + 0.3) = 2.64 N and its correction
    0.6 0.2 + 0.4 0.3 = 0.24 N; with 0.4 step of jitter the lag is a uniform 0.6-1.0 step,
    a mean share of 0.2 for step k - 1, 0.8 for k - 2 (a point's share of the interval:
    1 - s at the lag 0.6 + s, averaged): 0.8 2.2 + 0.2 3.3 = 2.42 N; before the first step,
    False."""
    from geoauv.core import laws

    ff = np.array([[1.0], [2.0], [3.0]])
    corrections = np.array([[0.1], [0.2], [0.3]])
    thrust, du = np.empty(1), np.empty(1)
    assert laws.lagged_thrust(ff, corrections, 3, 0.6, 0.0, thrust, du)
    assert thrust[0] == pytest.approx(2.64, abs=1e-12) and du[0] == pytest.approx(0.24,
                                                                                abs=1e-12)
    assert laws.lagged_thrust(ff, corrections, 3, 0.6, 0.4, thrust, du)
    assert thrust[0] == pytest.approx(2.42, abs=1e-12)
    assert not laws.lagged_thrust(ff, corrections, 1, 0.6, 0.0, thrust, du)


def test_the_thrust_felt_at_a_reading_is_the_command_acting_at_that_moment():
    """core.laws.acting_thrust by hand: the accelerometer read at t_k - L feels the command
    acting at that moment, not the interval's mix (lagged_thrust). Feedforward rows 1-4 N,
    corrections 0.1-0.4 N (command j: 1.1 (j + 1)), k = 3. Behind 0.6 step the reading is at
    t_2 + 0.4 dt: command 2 (3.3 N), also with 0.4 step of jitter (it arrives before
    0.4 dt); with 0.8 step it has arrived with probability 0.4 / 0.8, so 0.5 3.3 + 0.5 2.2
    = 2.75 N, which arrivals drawn as the loop draws them agree with; behind one whole
    step the reading is at t_2, before command 2 arrives: command 1 (2.2 N); without
    latency command 2; before the first command, False."""
    from geoauv.core import laws

    ff = np.array([[1.0], [2.0], [3.0], [4.0]])
    corrections = np.array([[0.1], [0.2], [0.3], [0.4]])
    thrust = np.empty(1)
    for lag, jitter, hand in ((0.6, 0.0, 3.3), (0.6, 0.4, 3.3), (0.6, 0.8, 2.75),
                              (1.0, 0.4, 2.2), (1.0, 0.0, 2.2), (0.0, 0.4, 3.3)):
        assert laws.acting_thrust(ff, corrections, 3, lag, jitter, thrust)
        assert thrust[0] == pytest.approx(hand, abs=1e-12), (lag, jitter)
    assert not laws.acting_thrust(ff, corrections, 1, 1.0, 0.4, thrust)
    # second method: arrivals s_j uniform in [0, 0.8) step; command j acts on
    # [j + s_j, j + 1 + s_{j+1}); the reading at 3 - 0.6 = 2.4 steps
    rng = np.random.default_rng(5)
    s = rng.uniform(0.0, 0.8, size=(200_000, 4))
    arrived = np.arange(4) + s < 2.4
    acting = np.where(arrived[:, 2], 2, 1)  # command 1 arrived before 1.8 < 2.4 always
    assert arrived[:, 1].all()
    drawn = (ff[acting, 0] + corrections[acting, 0]).mean()
    assert drawn == pytest.approx(2.75, abs=0.01)


def test_observer_learns_the_scale_of_the_feedforwards_drag_with_the_responsiveness():
    """The vehicle answers 10 x the model to the correction (c = 9), has a constant
    0.4 m/s^2 the model lacks and shows 0.9 of the feedforward's rotational-drag
    acceleration a beyond the model (s = 0.9; a a known sequence), so
    r = 0.4 + 9 x + 0.9 a. The first least-squares step from the prior (0, 0), both
    variances EXCESS_PRIOR = 10, no covariance, on dr = c dx + s da by hand:
    den = lambda + 10 dx^2 + 10 da^2, c = 10 dx dr / den, s = 10 da dr / den; after 120
    steps (c, s) is (9, 0.9) to 2 %, d = r - c x - s a, and the acceleration cancelled at
    step k is d (1 + c) / ((1 + c)^2 + V) + s a_k / (1 + c), V the variance of c: by then
    (d + s a_k) / (1 + c)."""
    from geoauv.core.laws import EXCESS_FORGETTING as lam

    steps = 600
    ad, bd, inverse = _double_integrator(steps + 1)
    a = np.zeros((steps + 1, 6))
    a[:, 0] = 0.8 * np.sin(0.37 * np.arange(steps + 1)) + 0.2
    obs = DisturbanceObserver((ad, bd), inverse, axes=(0,), gain=1.0, dragging=a)
    g = np.vstack((0.5 * DT * DT * np.eye(6), DT * np.eye(6)))
    e = np.zeros(12)
    obs.update(0, e, None)
    xs = []
    for k in range(1, steps + 1):
        du = np.array([0.5 if k % 2 else -0.3, 0.0])
        xs.append(du[0])  # x = du (1 m/s^2 per N)
        push = np.zeros(6)
        push[0] = 0.4 + 0.9 * a[k - 1, 0]
        e = ad[0] @ e + 10.0 * (bd[0] @ du) + g @ push
        cancel = obs.update(k, e, du)
        if k == 2:  # the first step with a change to learn from
            dx, da = xs[1] - xs[0], a[1, 0] - a[0, 0]
            dr = 9.0 * dx + 0.9 * da
            den = lam + 10.0 * dx * dx + 10.0 * da * da
            assert obs.excess[0] == pytest.approx(10.0 * dx * dr / den, rel=1e-9)
            assert obs.drag_scale[0] == pytest.approx(10.0 * da * dr / den, rel=1e-9)
    c, s = obs.excess[0], obs.drag_scale[0]
    assert c == pytest.approx(9.0, rel=1e-3)
    assert s == pytest.approx(0.9, abs=0.03)  # s unforgotten: c's early error fades as 1 / n
    d = 0.4 + 9.0 * xs[-1] + 0.9 * a[steps - 1, 0] - c * xs[-1] - s * a[steps - 1, 0]
    assert obs.estimate[0] == pytest.approx(d, rel=1e-9)
    doubt = obs.state.doubt[0]  # c's variance (checked by batch in the test above)
    assert cancel[0] == pytest.approx(d * (1.0 + c) / ((1.0 + c) ** 2 + doubt)
                                      + s * a[steps, 0] / (1.0 + c), rel=1e-9)
    assert cancel[0] == pytest.approx((d + s * a[steps, 0]) / (1.0 + c), rel=1e-5)  # c sure
    assert np.all(obs.drag_scale[1:] == 0.0)


def test_the_drag_share_starts_as_the_filters_on_a_rotation_axis():
    """On a rotation axis it learns (yaw) the observer starts believing the vehicle has none
    of the model's rotational drag: s = 1 with variance 1 (the Kalman filter's start), so its
    first command cancels the whole drag acceleration a_0 (c = 0, nothing learnt: d = 0,
    V = 0); an axis it does not learn, and a translational one it learns, keep s = 0 with
    EXCESS_PRIOR. The first least-squares step from that prior is the regularised least
    squares of the one step, solved here by numpy's lstsq on the whitened stack
    (dr = c dx + s da with noise variance lambda; c ~ (0, 10), s ~ (1, 1)); the vehicle
    answers 1 + c = 10 times, lacks 0.9 of the drag and has 0.4 rad/s^2 the model lacks."""
    from geoauv.core.laws import EXCESS_FORGETTING as lam

    steps = 4
    ad, bd, inverse = _double_integrator(steps + 1, n=6)
    a = np.zeros((steps + 1, 6))
    a[:, 5] = [0.2, 1.0, 2.4, 4.4, 6.0]  # a turn's start: the model's drag grows
    obs = DisturbanceObserver((ad, bd), inverse, axes=(0, 5), gain=1.0, dragging=a)
    assert obs.drag_scale.tolist() == [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    assert obs.state.drag_spread.tolist() == [10.0] * 5 + [1.0]
    g = np.vstack((0.5 * DT * DT * np.eye(6), DT * np.eye(6)))
    e = np.zeros(12)
    assert obs.update(0, e, None)[5] == pytest.approx(0.2, rel=1e-12)  # a_0 cancelled
    xs = []
    for k in range(1, 3):
        du = np.zeros(6)
        du[5] = 0.5 if k % 2 else -0.3
        xs.append(du[5])
        push = np.zeros(6)
        push[5] = 0.4 + 0.9 * a[k - 1, 5]
        e = ad[0] @ e + 10.0 * (bd[0] @ du) + g @ push
        obs.update(k, e, du)
    dx, da = xs[1] - xs[0], a[1, 5] - a[0, 5]
    dr = 9.0 * dx + 0.9 * da
    rows = np.array([[dx, da] / np.sqrt(lam), [1.0 / np.sqrt(10.0), 0.0], [0.0, 1.0]])
    (c, s), *_ = np.linalg.lstsq(rows, np.array([dr / np.sqrt(lam), 0.0, 1.0]), rcond=None)
    assert obs.excess[5] == pytest.approx(c, rel=1e-9)
    assert obs.drag_scale[5] == pytest.approx(s, rel=1e-9)


def test_the_drag_scale_is_not_forgotten_between_turns():
    """s is a constant of the vehicle: over 300 steps in which a does not change (a straight
    stretch, da = 0) c's variance grows by 1 / lambda a step up to EXCESS_SPREAD_MAX while
    s's stays as the last turn left it; forgetting it too (the tenth session's first try)
    had let one step of the next turn throw s from 2 to 4.5."""
    from geoauv.core.laws import EXCESS_FORGETTING as lam
    from geoauv.core.laws import EXCESS_SPREAD_MAX

    st = disturbance_state()
    laws._least_squares(st, 0, 1.0, 0.5, 2.0)  # one turning step
    after_turn = st.drag_spread[0], st.spread[0], st.cross[0]
    for _ in range(300):
        laws._least_squares(st, 0, 0.0, 0.0, 0.0)  # nothing excites either
    assert st.drag_spread[0] == after_turn[0]
    assert st.spread[0] == pytest.approx(min(after_turn[1] / lam**300, EXCESS_SPREAD_MAX))
    assert st.cross[0] == pytest.approx(after_turn[2] / np.sqrt(lam) ** 300)

def _dragged_scale(lag_known: bool, latency: float, steps: int = 2000) -> tuple[float, float]:
    """(c, s) learnt by the end on a double integrator whose white-noise corrections and a
    turn-like feedforward drag acceleration a (+-4 m/s^2, reversing every 20 steps, the
    model's drag the vehicle lacks) arrive a uniform [0, 0.02 s) late, each held until the
    next arrives, its velocity seen ``latency`` s old: the vehicle shows (1 + 9) times the
    correction's integral, 0.9 times a's and 0.4 m/s^2 (exact velocities). ``lag_known``:
    the observer weights a over the interval like the corrections (else as if on time)."""
    jitter = 0.02
    rng = np.random.default_rng(1)
    ad, bd, inverse = _double_integrator(steps)
    a = np.zeros((steps, 6))
    a[:, 0] = 4.0 * np.sign(np.sin(2.0 * np.pi * (np.arange(steps) + 0.5) / 40.0))
    obs = DisturbanceObserver((ad, bd), inverse, axes=(0,), gain=1.0, dragging=a,
                              jitter_steps=jitter / DT)
    u = np.zeros((steps, 2))
    u[:, 0] = rng.normal(0.0, 1.0, steps)
    arrive = DT * np.arange(steps) + jitter * rng.random(steps)
    until = np.append(arrive[1:], np.inf)
    for k in range(1, steps):
        seen = k * DT - latency
        e = np.zeros(12)
        held = np.clip(np.minimum(until, seen) - np.maximum(arrive, 0.0), 0.0, None)
        e[6] = 10.0 * float(u[:, 0] @ held) + 0.9 * float(a[:, 0] @ held) + 0.4 * seen
        obs.update(k, e, interval_correction(u, k, latency / DT, jitter / DT),
                   latency / DT if lag_known else 0.0)
    return float(obs.excess[0]), float(obs.drag_scale[0])


@pytest.mark.parametrize("latency", [0.0, 0.03, 0.05])
def test_the_drag_scale_is_learnt_over_the_commands_interval(latency):
    """The feedforward's drag is part of the command: behind 0, 30 and 50 ms of latency and
    20 ms of jitter the observer, weighting a over the interval its errors were seen at as it
    weights the corrections, learns the vehicle's c = 9 and s = 0.9; taking a as seen on
    time (its latency unknown) it learns s far off."""
    c, s = _dragged_scale(True, latency)
    assert (c, s) == pytest.approx((9.0, 0.9), abs=0.3)
    if latency > 0.0:
        assert abs(_dragged_scale(False, latency)[1] - 0.9) > 0.3


def test_the_doubt_is_the_least_squares_variance_of_the_responsiveness():
    """y = c phi + n, c = 2, n white of sd 0.3, phi white of sd 0.5, through the observer's
    least squares (forgetting lambda) 300 steps on 200 runs: by hand its covariance is
    sigma^2 P, P = (1 - lambda) / E[phi^2] once the prior is forgotten: 0.0072; the doubt
    is that. The spread of c over the runs is the forgotten weights' sigma^2 sum(w^2 phi^2)
    / sum(w phi^2)^2 = sigma^2 (1 - lambda) / ((1 + lambda) E[phi^2]) = 0.00364: the doubt
    is conservative by 1 + lambda. An axis not observed has none."""
    from geoauv.core.laws import EXCESS_FORGETTING as lam

    rng = np.random.default_rng(7)
    mask = np.zeros(6)
    mask[0] = 1.0
    learnt, doubts = [], []
    for _ in range(200):
        st = disturbance_state()
        for phi in rng.normal(0.0, 0.5, 300):
            laws._least_squares(st, 0, 2.0 * phi + rng.normal(0.0, 0.3), phi, 0.0)
        laws.excess_doubt(st, mask)
        learnt.append(st.excess[0])
        doubts.append(st.doubt[0])
        assert np.all(st.doubt[1:] == 0.0)
    p = (1.0 - lam) / 0.25
    assert np.mean(doubts) == pytest.approx(0.09 * p, rel=0.1)
    assert np.var(learnt) == pytest.approx(0.09 * p / (1.0 + lam), rel=0.2)


def test_the_disturbance_is_cancelled_with_the_share_that_minimises_the_expected_miss(
        planned):  # noqa: F811
    """A vehicle that answers (1 + c) times the model's acceleration to the force -M f d
    is left with d (1 - (1 + c) f). Over c of mean 0.5 and variance V = 2 (normal draws),
    the f that minimises the mean square of that (scipy's bounded search) is the command's share of
    d: (1 + 0.5) / (1.5^2 + 2) = 0.353, not 1 / 1.5 = 0.667; with V = 0 it is 1 / 1.5. The
    share is read off the LQR force of the short mission's tracker with and without d."""
    tracker = Tracker(planned, FlightSettings(control="lqr"))
    metric = planned.vehicle.metric
    rng = np.random.default_rng(3)
    for doubt in (2.0, 0.0):
        c = 0.5 + np.sqrt(doubt) * rng.standard_normal(20000)
        best = minimize_scalar(lambda f, c=c: np.mean((1.0 - (1.0 + c) * f) ** 2),
                               bounds=(0.0, 1.0), method="bounded", options={"xatol": 1e-6}).x
        sigma = {}
        for d in (0.0, 0.3):
            st = disturbance_state()
            st.excess[4], st.doubt[4], st.estimate[4] = 0.5, doubt, d
            sigma[d] = np.empty(6)
            laws.lqr_force(tracker.controller, 10, np.zeros(12), st, True, sigma[d])
        share = np.linalg.solve(metric, sigma[0.0] - sigma[0.3])[4] / 0.3
        assert share == pytest.approx(best, abs=2e-3)
    assert share == pytest.approx(1.0 / 1.5, rel=1e-12)
