"""The delay margin with and without the latency predictor (control/margin.py): the frozen
loop's spectral radius against hand-derived characteristic polynomials, the predictor's
linear map against its formula, and where the margin is applied (mission run, robust,
a direct fly())."""

import numpy as np
import pytest

from geoauv.control.margin import MarginWarning, _radius, predictor_map
from geoauv.core import laws

SHORT = ('[mission]\nname = "short heave"\nvehicle = "lauv"\nreparameterization = "quintic"\n'
         '[start]\nposition_m = [0.0, 0.0, 1.0]\neuler_deg = [0.0, 0.0, 0.0]\n[[segment]]\n'
         'name = "down"\nmotion = "heave"\namount = 0.1\nduration_s = 4.0\n')  # 80 steps


def _largest_root(coefficients) -> float:
    return float(np.max(np.abs(np.roots(coefficients))))


def test_scalar_loop_with_a_predicted_sample_of_latency_by_hand():
    """Truth e+ = a e + b u, u = -k e' with one sample of latency (sub = 1, lag = 1).
    No predictor, e' = e_{s-1}: z^2 - a z + b k = 0. Predictor e' = p e_{s-1} + q u_{s-1}
    (the model's a, b): state (e_s, e_{s-1}, u_{s-1}) gives
    det = z [z^2 + (k q - a) z + k (b p - a q)] (expanded by hand along the first row);
    an exact model (p = a, q = b) leaves the root a - b k of the loop without latency."""
    a, b, k = 1.2, 0.5, 2.2
    ad, bd, gain = np.array([[a]]), np.array([[b]]), np.array([[k]])
    assert _radius(ad, bd, gain, 1, 0) == pytest.approx(abs(a - b * k), abs=1e-12)
    assert _radius(ad, bd, gain, 1, 1) == pytest.approx(np.sqrt(b * k), abs=1e-12)  # 1.049
    exact = (np.array([[a]]), np.array([[b]]))
    assert _radius(ad, bd, gain, 1, 1, exact) == pytest.approx(abs(a - b * k), abs=1e-12)
    for p, q in ((1.1, 0.6), (1.3, 0.35), (0.9, 0.9)):  # the model off the truth
        hand = _largest_root([1.0, k * q - a, k * (b * p - a * q)])
        got = _radius(ad, bd, gain, 1, 1, (np.array([[p]]), np.array([[q]])))
        assert got == pytest.approx(hand, abs=1e-12)
    # (1.1, 0.6): z^2 + 0.12 z - 0.374, roots 0.5545 and -0.6745: stable where the
    # unpredicted loop (1.049) is not
    assert _radius(ad, bd, gain, 1, 1, (np.array([[1.1]]), np.array([[0.6]]))) < 1.0


def test_scalar_loop_with_latency_inside_a_command_step_by_hand():
    """sub = 2 samples a step, lag = 1: the command of the step is u = -k e_{s-1}, held
    over two samples: e_{s+1} = a e_s + b u, e_{s+2} = a^2 e_s + (a + 1) b u, and the next
    command reads e_{s+1}. On (e_s, e_{s-1}) -> (e_{s+2}, e_{s+1}):
    M = [[a^2, -(a + 1) b k], [a, -b k]], z^2 - (a^2 - b k) z + a b k = 0 (complex here:
    |z| = sqrt(a b k))."""
    a, b, k = 1.05, 0.2, 1.5
    hand = _largest_root([1.0, -(a * a - b * k), a * b * k])
    assert hand == pytest.approx(np.sqrt(a * b * k), abs=1e-12)
    assert _radius(np.array([[a]]), np.array([[b]]), np.array([[k]]), 2, 1) == pytest.approx(
        hand, abs=1e-12)


def test_scalar_loop_with_a_late_command_by_hand():
    """sub = 2, no latency, the command arriving one sample into its step (jitter): u = -k e_s,
    e_{s+1} = a e_s + b u_prev, e_{s+2} = a e_{s+1} + b u. On (e_s, u_prev):
    M = [[a^2 - b k, a b], [-k, 0]], z^2 - (a^2 - b k) z + a b k = 0; arriving at the start
    (late = 0) it is the loop without delay, e_{s+2} = (a^2 - (a + 1) b k) e_s."""
    a, b, k = 1.05, 0.2, 1.5
    ad, bd, gain = np.array([[a]]), np.array([[b]]), np.array([[k]])
    hand = _largest_root([1.0, -(a * a - b * k), a * b * k])
    assert _radius(ad, bd, gain, 2, 0, late=1) == pytest.approx(hand, abs=1e-12)
    assert _radius(ad, bd, gain, 2, 0, late=0) == pytest.approx(abs(a * a - (a + 1) * b * k),
                                                                abs=1e-12)


def test_the_predictor_map_is_the_kernels_formula():
    """predicted_error with Ad = I, G^-1 = 2 I, no disturbance d, learnt c: by hand
    e + f (Bd du + [0; G (c * G^-1 (Bd du)_vel)]) = e + f [Bd_pose du; (1 + c) Bd_vel du],
    so P_e = I, P_u = f [Bd_pose; diag(1 + c) Bd_vel]; the drift is left out."""
    rng = np.random.default_rng(3)
    n, f = 4, 0.6
    bd = rng.normal(size=(1, 12, n))
    models = laws.Disturbance(np.eye(12)[None], bd, 2.0 * np.eye(6)[None],
                              rng.normal(size=(1, 12)), np.ones(6), 0.3, np.zeros((1, 6)))
    c = np.array([0.0, 0.0, 0.5, 0.0, 8.0, 0.0])
    p_e, p_u = predictor_map(models, c, 0, f)
    np.testing.assert_allclose(p_e, np.eye(12), atol=1e-12)
    hand = f * np.vstack((bd[0, :6], (1.0 + c)[:, None] * bd[0, 6:]))
    np.testing.assert_allclose(p_u, hand, atol=1e-12)


@pytest.mark.parametrize("first_unstable", [1, 2, 3, 7, 8, 13, 32, 49, 50, None])
def test_the_margin_search_finds_the_first_unstable_latency(monkeypatch, first_unstable):
    """delay_margin against a loop whose radius is known: stable below ``first_unstable``
    samples (None: stable up to MAX_LAG_S = 50 samples of h = 0.01 s). The margin is the
    last stable lag (by hand: first_unstable - 1 samples), and no lag beyond twice it (or
    beyond 50) is tried."""
    from types import SimpleNamespace

    from geoauv.control import margin

    tried = []

    def radius_of(tracker, vehicle, sub):
        def radius(lag):
            tried.append(lag)
            return 2.0 if first_unstable is not None and lag >= first_unstable else 0.5
        return radius

    monkeypatch.setattr(margin, "_radius_of", radius_of)
    got = margin.delay_margin(SimpleNamespace(dt=0.05), None, 5)  # h = 0.01 s, top 50
    last_stable = 50 if first_unstable is None else first_unstable - 1
    assert got == pytest.approx(0.01 * last_stable, abs=1e-12)
    assert max(tried) <= min(50, 2 * max(1, last_stable))


def test_mission_run_with_the_predictor_names_it_when_refused(tmp_path, capsys):
    """The margin with --predict is the predicted loop's (lauv-as-built, onboard: still
    beyond at 30 ms with the one-axis gyro): one line naming the latency and the predictor,
    exit 2, no output."""
    from geoauv.cli import main

    out = tmp_path / "run"
    assert main(["mission", "run", "mission1", "--truth", "lauv-as-built", "--latency", "0.03",
                 "--feedback", "onboard", "--quantize", "--predict",
                 "--out", str(out), "--no-figures"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--latency 0.03: " in err[0], err
    assert "latency predictor" in err[0], err
    assert not out.exists()


def test_a_direct_fly_beyond_the_margin_warns_before_flying():
    """fly() with LQR, no shared tracker and 50 ms on lauv (whose loop is linearly unstable
    at 50 ms without the predictor, tests/test_core.py): one MarginWarning naming the field
    and value; the flight is flown."""
    from geoauv.control.flight import FlightSettings, fly
    from geoauv.runner import plan_mission_ref

    planned = plan_mission_ref("mission1")
    with pytest.warns(MarginWarning, match=r"latency_s = 0\.05: beyond the delay margin") as w:
        result = fly(planned, planned.vehicle, FlightSettings(latency_s=0.05))
    assert len(w) == 1 and len(result.t) > 1


def test_robust_refuses_a_nominal_latency_beyond_the_margin(tmp_path, capsys):
    """robust with LQR and a nominal latency of 0.3 s: refused in one line before any
    sample (no output folder)."""
    from geoauv.cli import main

    spec = tmp_path / "u.toml"
    spec.write_text('[parameter."drag.D1"]\ndistribution = "normal"\nsigma = 0.1\n'
                    'scale = "relative"\n')
    out = tmp_path / "r"
    assert main(["robust", "mission1", "--samples", "2", "--uncertainty", str(spec),
                 "--control", "lqr", "--latency", "0.3", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--latency 0.3: beyond" in err[0] and "delay margin" in err[0], err
    assert not out.exists()


def test_a_loop_unstable_without_latency_is_named_so(tmp_path, capsys):
    """lauv-as-built with the one-axis gyro: its disturbance observer cannot learn the pitch
    responsiveness (c = 0 there), so the rate feedback designed for the model's pitch inertia
    (0.2213, ten times the vehicle's 0.0224) is never scaled down and the frozen loop is
    unstable with no latency at all; the refusal says that, not merely 'margin 0'. The same
    plan with imu3, which learns c in pitch, is stable without latency."""
    from geoauv.control.flight import FlightSettings, Tracker
    from geoauv.control.margin import STABLE, loop_radius
    from geoauv.runner import plan_mission_ref
    from geoauv.vehicle import Vehicle

    planned, truth = plan_mission_ref("mission1"), Vehicle.load("lauv-as-built")
    radius = {imu: loop_radius(Tracker(planned, FlightSettings(feedback="onboard", imu=imu)),
                               truth, 5) for imu in ("gyro1", "imu3")}
    assert radius["gyro1"] > STABLE > radius["imu3"], radius
    err = _refused(tmp_path, capsys, ["--feedback", "onboard"])
    assert "unstable even without latency" in err and "spectral radius" in err, err


def _refused(tmp_path, capsys, extra) -> str:
    from geoauv.cli import main

    out = tmp_path / "run"
    assert main(["mission", "run", "mission1", "--truth", "lauv-as-built", "--latency", "0.03",
                 *extra, "--out", str(out), "--no-figures"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and not out.exists(), err
    return err[0]


def test_beyond_margin_flies_with_one_warning_line(tmp_path, capsys):
    """--beyond-margin (robust's reproduce lines): the latency the margin refuses is flown,
    with one warning line naming the latency and the margin."""
    from geoauv.cli import main

    out = tmp_path / "run"
    assert main(["mission", "run", "mission1", "--truth", "lauv-as-built", "--latency", "0.03",
                 "--beyond-margin", "--out", str(out), "--no-figures"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("geoauv: warning: --latency 0.03: beyond the "
                                               "delay margin"), err
    assert (out / "summary.json").exists()


def _filtered_growth(tracker, truth, k: int, lag: int, steps: int = 300) -> float:
    """The frozen loop of step k simulated sample by sample WITH the Kalman filter: the
    filter's prediction over a step (core.kalman.predict on unit vectors: the identified
    model's Ad, Bd, the yaw rate held), its gain K = P C^T (C P C^T + R)^-1 from its own
    covariance recursion frozen at that step until it settles, corrected by the tilt, depth
    and yaw gyro rows of the error read at t_k - L, predicting under the interval's expected
    shares of the corrections (laws.expected_correction over 0.4 step of jitter); then the
    latency predictor and the learnt gains as the margin has them; the command 2 samples
    late (20 ms of jitter), the previous held until then. Returns the growth a command step
    of the envelope of the roll and pitch errors and their rates (what capsizes; the modes
    nothing measures, horizontal position and heading, drift linearly in the filter's dead
    reckoning, at 1)."""
    from geoauv.control import margin
    from geoauv.control.lqr import linear_models
    from geoauv.core import kalman, laws

    sub, late, h = 5, 2, tracker.dt / 5
    kal, n = tracker.observer.models, tracker.feedforward.shape[1]
    mid = tracker.t[k] + 0.5 * tracker.dt
    ad, bd, _ = linear_models(truth, tracker.plan.pose(mid)[None, :3, :3],
                              tracker.plan.body_velocity(mid)[None], h)
    ad, bd = ad[0], bd[0]
    gain = margin.learnt_gains(tracker, truth)[k]
    predictor = margin.predictor_map(tracker.disturbance.models,
                                     margin.learnt_excess(tracker, truth), k, lag / sub)
    rate = np.ascontiguousarray(tracker.step_plan[2][k - 1, 3:])

    def predicted(e, du):
        one = kalman.kalman_state()
        one.x[:] = e
        kalman.predict(kal, one, k - 1, du, np.zeros(12), False, rate,
                       (np.zeros(3), np.zeros(3), np.zeros(3)))
        return one.x.copy()

    a_f = np.column_stack([predicted(np.eye(12)[i], np.zeros(n)) for i in range(12)])
    b_f = np.column_stack([predicted(np.zeros(12), np.eye(n)[i]) for i in range(n)])
    tilt = tracker.step_plan[1][k][2, :3]  # R_p^T e3
    c = np.zeros((5, 12))
    c[:3, 3:6] = [[0, -tilt[2], tilt[1]], [tilt[2], 0, -tilt[0]], [-tilt[1], tilt[0], 0]]
    c[3, :3], c[4, 11] = tilt, 1.0
    noise = np.diag(np.square(np.r_[np.full(3, kal.sd[0]), kal.sd[1], kal.sd[2]]))
    state, k_gain = kalman.kalman_state(), None
    for _ in range(3000):
        last = k_gain
        k_gain = state.p @ c.T @ np.linalg.inv(c @ state.p @ c.T + noise)
        state.p[:, :] = state.p - k_gain @ c @ state.p
        kalman.predict(kal, state, k - 1, np.zeros(n), np.zeros(12), False, rate,
                       (np.zeros(3), np.zeros(3), np.zeros(3)))
        if last is not None and np.abs(k_gain - last).max() < 1e-10:
            break
    rows = np.zeros((6, 5))
    for j in range(5):
        rows[5 - j, j] = 1.0  # at step 6, row 5 - j holds du_{k-1-j}
    shares = np.zeros(5)
    assert laws.expected_correction(rows, 6, lag / sub, 0.4, shares)
    e = np.zeros(12)
    e[4], e[10] = 1e-3, 1e-3  # a pitch and pitch rate error
    history = [e.copy() for _ in range(lag + 1)]
    x, dus, peaks = np.zeros(12), [np.zeros(n) for _ in range(5)], []
    for _ in range(steps):
        read = history[-1 - lag]
        acted = sum(w * du for w, du in zip(shares, dus[::-1][:5], strict=True))
        prior = a_f @ x + b_f @ acted
        x = prior + k_gain @ (c @ read - c @ prior)
        u = -gain @ (predictor[0] @ x + predictor[1] @ dus[-1])
        for i in range(sub):
            history.append(ad @ history[-1] + bd @ (dus[-1] if i < late else u))
        dus.append(u)
        peaks.append(max(np.abs(v[[3, 4, 9, 10]]).max() for v in history[-sub:]))
    return (max(peaks[-20:]) / max(peaks[-120:-100])) ** (1 / 100)


def test_the_kalman_filter_in_the_frozen_loop_by_a_second_method():
    """The one-axis gyro with an identification (mission 1 on lauv-as-built, issue 28's
    table's scales, the predictor, 20 ms of jitter): the margin's frozen loop sees the error
    itself (margin's docstring: the filter's estimation error does not depend on the
    commands). Simulated with the Kalman filter in it (:func:`_filtered_growth`) at a
    straight step of the plan, the loop is stable at every latency the margin's loop is
    (0 to 50 ms: its spectral radius below STABLE) and unstable at 80 ms, which the margin
    refuses (mission 1 reaches 27 deg there, the route and mission 3 capsize). The filter
    smooths what the loop acts on: with it the loop takes 60 ms at this step (growth 0.974
    a step; the route flies 4.6-7.0 deg at 60 ms), without it 50 ms (radius 1.043 at
    60 ms), so the margin errs by a sample on the safe side."""
    from geoauv.control import margin
    from geoauv.control.flight import FlightSettings, Tracker
    from geoauv.control.lqr import Weights, linear_models
    from geoauv.runner import plan_mission_ref
    from geoauv.vehicle import Vehicle

    planned, truth = plan_mission_ref("mission1"), Vehicle.load("lauv-as-built")
    tracker = Tracker(planned, FlightSettings(
        feedback="onboard", quantize=True, latency_s=0.05, jitter_s=0.02, predict=True,
        weights=Weights(0.005, 2, 0.05, 20, 0.3, 10), identified=truth))
    k = int(margin.checked_steps(tracker)[3])  # the plan's straight run
    mid = tracker.t[k] + 0.5 * tracker.dt
    ad, bd, _ = linear_models(truth, tracker.plan.pose(mid)[None, :3, :3],
                              tracker.plan.body_velocity(mid)[None], 0.01)
    gain, excess = margin.learnt_gains(tracker, truth)[k], margin.learnt_excess(tracker, truth)

    def radius(lag):
        return margin._radius(ad[0], bd[0], gain, 5, lag, margin.predictor_map(
            tracker.disturbance.models, excess, k, lag / 5) if lag else None, 2)

    assert all(radius(lag) < margin.STABLE for lag in range(6)) and radius(8) > margin.STABLE
    assert all(_filtered_growth(tracker, truth, k, lag) < 0.99 for lag in (1, 3, 5))
    assert _filtered_growth(tracker, truth, k, 8) > 1.2


def test_the_one_axis_gyro_with_an_identification_is_refused_where_it_capsizes():
    """lauv-as-built, gyro1, --identified lauv-as-built, issue 28's table's weights, 20 ms of
    jitter, the predictor: with the filter behind the latency (core.laws.lagged_thrust,
    acting_thrust) every plan of the table flies within 3 deg at 30 and 50 ms
    (benchmarks/bench_as_built.py) and the margin lets them fly; at 80 ms mission 3
    capsizes (180 and 132 deg on seeds 0 and 1) and the margin refuses it before the
    flight."""
    from geoauv.control.flight import FlightSettings, Tracker, fly
    from geoauv.control.lqr import Weights
    from geoauv.control.margin import check_latency
    from geoauv.errors import InputError
    from geoauv.runner import plan_mission_ref
    from geoauv.vehicle import Vehicle

    planned, truth = plan_mission_ref("mission3"), Vehicle.load("lauv-as-built")
    settings = FlightSettings(feedback="onboard", quantize=True, latency_s=0.08, jitter_s=0.02,
                              predict=True, weights=Weights(0.005, 2, 0.05, 20, 0.3, 10),
                              identified=truth)
    tracker = Tracker(planned, settings)
    assert check_latency(tracker, truth, 0.05, 5) >= 0.05
    with pytest.raises(InputError, match="latency_s = 0.08: beyond the delay margin"):
        check_latency(tracker, truth, 0.08, 5)
    assert fly(planned, truth, settings, tracker).max_tracking_error["attitude_deg"] > 90.0


def test_the_one_axis_gyro_learning_its_inertia_is_refused_where_it_misses_the_target():
    """lauv-as-built, gyro1 from the sensors alone with --learn-inertia (the filter learns
    the pitch c and hands it to the command), the table's weights, the predictor: the margin
    takes the learnt c on pitch as it takes the observer's on the gyro's axes, (G^-1_model /
    G^-1_vehicle)_pitch - 1 from the two vehicle files (about 8.9), and lets 50 ms with 20 ms
    of jitter fly (mission 3 flies within 3 deg at 30 and 50 ms, bench_as_built
    --learn-inertia); without the option nothing learns pitch and every latency is refused.
    At 80 ms without jitter it is refused, and flown there it misses the table's 3 deg (it
    capsized there until the filter's regressors of issue 28's thirteenth session)."""
    from geoauv.control.flight import FlightSettings, Tracker, fly
    from geoauv.control.lqr import Weights
    from geoauv.control.margin import check_latency, learnt_excess
    from geoauv.errors import InputError
    from geoauv.runner import plan_mission_ref
    from geoauv.vehicle import Vehicle

    planned, truth = plan_mission_ref("mission3"), Vehicle.load("lauv-as-built")
    model = Vehicle.load("lauv")
    pitch = truth.metric_inverse[4, 4] / model.metric_inverse[4, 4] - 1.0
    base = dict(feedback="onboard", quantize=True, latency_s=0.05, jitter_s=0.02,
                predict=True, weights=Weights(0.005, 2, 0.05, 20, 0.3, 10))
    learning = Tracker(planned, FlightSettings(**base, learn_inertia=True))
    assert learnt_excess(learning, truth)[4] == pytest.approx(pitch)
    assert check_latency(learning, truth, 0.05, 5) >= 0.05  # with 20 ms of jitter
    alone = Tracker(planned, FlightSettings(**base))
    assert learnt_excess(alone, truth)[4] == 0.0
    with pytest.raises(InputError, match="beyond the delay margin 0 s"):
        check_latency(alone, truth, 0.03, 5)
    late = FlightSettings(**{**base, "latency_s": 0.08, "jitter_s": 0.0}, learn_inertia=True)
    tracker = Tracker(planned, late)
    with pytest.raises(InputError, match="latency_s = 0.08: beyond the delay margin"):
        check_latency(tracker, truth, 0.08, 5)
    assert fly(planned, truth, late, tracker).max_tracking_error["attitude_deg"] > 3.0


def test_margin_gains_choose_the_stiffest_scales_the_margin_proves_stable(tmp_path, capsys):
    """mission run --margin-gains (lauv-as-built, gyro1, --identified lauv-as-built, 50 ms
    and 20 ms of jitter, the predictor, issue 28's table's scales 2 deg and 20 deg/s, whose
    margin, 0.05 s, does not cover 70 ms; a 4 s heave, a small case of the table's plans):
    the scales flown are the given ones times a SOFTENING factor, printed and in
    summary.json; the frozen loop with them is stable at every latency up to 70 ms and with
    the factor before it is not (the rule); the flight stays within 3 deg."""
    import json
    from dataclasses import replace

    from geoauv.cli import main
    from geoauv.control.flight import SOFTENING, FlightSettings, Tracker
    from geoauv.control.lqr import Weights
    from geoauv.control.margin import covers
    from geoauv.runner import plan_mission_ref
    from geoauv.vehicle import Vehicle

    mission = tmp_path / "short.toml"
    mission.write_text(SHORT)
    out = tmp_path / "run"
    assert main(["mission", "run", str(mission), "--truth", "lauv-as-built", "--feedback",
                 "onboard", "--quantize", "--latency", "0.05", "--jitter", "0.02", "--predict",
                 "--identified", "lauv-as-built", "--lqr-scales", "0.005,2,0.05,20,0.3,10",
                 "--margin-gains", "--out", str(out), "--no-figures"]) == 0
    scales = json.loads((out / "summary.json").read_text())
    flown = scales["max_tracking_error"]["attitude_deg"]
    scales = scales["lqr_scales"]
    factor = scales["attitude_deg"] / 2.0
    assert factor in SOFTENING and factor > 1.0
    assert scales == {"position_m": 0.005, "attitude_deg": 2.0 * factor, "velocity_m_s": 0.05,
                      "rate_deg_s": 20.0 * factor, "thrust_n": 0.3, "terminal": 10.0}
    line = (f"LQR scales from the delay margin: attitude {2.0 * factor:g} deg, rate "
            f"{20.0 * factor:g} deg/s")
    assert line in capsys.readouterr().out
    assert flown <= 3.0
    planned, truth = plan_mission_ref(str(mission)), Vehicle.load("lauv-as-built")
    base = Weights(0.005, 2, 0.05, 20, 0.3, 10)
    settings = FlightSettings(feedback="onboard", quantize=True, latency_s=0.05,
                              jitter_s=0.02, predict=True, identified=truth)
    for f, stable in ((factor, True), (SOFTENING[SOFTENING.index(factor) - 1], False)):
        weights = replace(base, attitude_deg=2.0 * f, rate_deg_s=20.0 * f)
        assert covers(Tracker(planned, replace(settings, weights=weights)), truth, 5,
                      0.07) is stable
