"""Closed-loop flight: linearisation against finite differences, physical consistency of the
recorded steps, LQR tracking on a vehicle unlike the model, limits never exceeded."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import solve_discrete_are

from geoauv import dynamics, se3
from geoauv.control.flight import FlightSettings, fly
from geoauv.control.linearize import discretize, error_jacobians, tracking_error
from geoauv.control.lqr import Weights, gains, linear_models
from geoauv.errors import InputError
from geoauv.motion import Plan
from geoauv.runner import Planned, plan_mission_ref
from geoauv.vehicle import Vehicle


def _error_rate(vehicle, rot_p, xi_p, u_p, e, u):
    """d/dt of e = (log(g_p^-1 g), xi - xi_p) by the nonlinear model (a second derivation:
    the group kinematics through se3.exp/log and the coordinate form of the dynamics)."""
    eta, xi = e[:6], xi_p + e[6:]
    h = 1e-6
    step = [se3.log(se3.exp(-s * h * xi_p) @ se3.exp(eta) @ se3.exp(s * h * xi)) for s in (1, -1)]
    eta_dot = (step[0] - step[1]) / (2 * h)
    rot = rot_p @ se3.exp(np.r_[0, 0, 0, eta[3:]])[:3, :3]
    tm = vehicle.thruster_matrix
    acc = dynamics.acceleration_coordinate(vehicle, rot, xi, tm @ u)
    acc_p = dynamics.acceleration_coordinate(vehicle, rot_p, xi_p, tm @ u_p)
    return np.concatenate((eta_dot, acc - acc_p))


def test_error_jacobians_match_finite_differences(lauv, rng):
    vehicle = dataclasses.replace(lauv, center_of_gravity=(0.002, -0.001, 0.004),
                                  center_of_buoyancy=(0.001, 0.003, -0.01))
    for _ in range(3):
        rot_p = se3.exp(np.r_[0, 0, 0, rng.normal(size=3)])[:3, :3]
        xi_p = rng.uniform(0.05, 0.4, size=6) * rng.choice([-1, 1], size=6)
        u_p = rng.normal(size=6)
        a, b = error_jacobians(vehicle, rot_p, xi_p)
        eps = 1e-5
        a_fd = np.column_stack([
            (_error_rate(vehicle, rot_p, xi_p, u_p, eps * col, u_p)
             - _error_rate(vehicle, rot_p, xi_p, u_p, -eps * col, u_p)) / (2 * eps)
            for col in np.eye(12)])
        b_fd = np.column_stack([
            (_error_rate(vehicle, rot_p, xi_p, u_p, np.zeros(12), u_p + eps * col)
             - _error_rate(vehicle, rot_p, xi_p, u_p, np.zeros(12), u_p - eps * col)) / (2 * eps)
            for col in np.eye(6)])
        assert np.allclose(a, a_fd, atol=1e-5 * np.abs(a).max())
        assert np.allclose(b, b_fd, atol=1e-6)


def test_stacked_error_jacobians_are_each_points_own(rng):
    # The tracker linearises all steps in one pass: each slice of the stack must be the
    # one-point linearisation (checked above against finite differences) of its own point,
    # on the BlueROV2 (linear damping, 8 thrusters) and on the LAUV.
    for name in ("bluerov2-heavy", "lauv"):
        vehicle = Vehicle.load(name)
        rots = np.array([se3.exp(np.r_[0, 0, 0, rng.normal(size=3)])[:3, :3] for _ in range(5)])
        twists = rng.normal(size=(5, 6))
        a, b = error_jacobians(vehicle, rots, twists)
        assert a.shape == (5, 12, 12) and b.shape == (12, len(vehicle.thrusters))
        for k in range(5):
            assert np.array_equal(a[k], error_jacobians(vehicle, rots[k], twists[k])[0])


def test_time_varying_gains_reach_the_steady_state_riccati_gain(lauv):
    # Constant (A, B) over a long horizon: the first gain of the backward recursion is the
    # infinite-horizon one, K = (R + B^T P B)^-1 B^T P A with P from scipy's discrete
    # algebraic Riccati solver (a second method).
    rot, xi = np.eye(3), np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.05])
    a_all, b_all, _ = linear_models(lauv, rot[None], xi[None], 0.05)
    weights = Weights()
    q, r = weights.state_cost(), weights.input_cost(b_all.shape[2])
    k = gains(np.repeat(a_all, 4000, axis=0), np.repeat(b_all, 4000, axis=0), weights)[0]
    a, b = a_all[0], b_all[0]
    p = solve_discrete_are(a, b, q, r)
    expected = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
    assert np.allclose(k, expected, rtol=1e-6, atol=1e-6 * np.abs(expected).max())


def test_plan_states_are_plan_pose_value_for_value():
    # The plan drift samples the plan once per step: the same numbers as plan.pose and
    # plan.body_velocity at each time, so flights stay bit-identical.
    for name in ("mission3", "bluerov2-transect"):
        plan = plan_mission_ref(name).plan
        t = np.arange(int(plan.duration * 20) + 1) / 20.0
        poses, twists = plan.states(t)
        for k, time in enumerate(t):
            assert np.array_equal(poses[k], plan.pose(time))
            assert np.array_equal(twists[k], plan.body_velocity(time))


def test_zero_order_hold_discretisation_of_a_double_integrator():
    # x'' = u held over dt: Ad = [[1, dt], [0, 1]], Bd = [dt^2 / 2, dt] (by hand).
    ad, bd = discretize([[0, 1], [0, 0]], [[0], [1]], 0.1)
    assert np.allclose(ad, [[1, 0.1], [0, 1]]) and np.allclose(bd, [[0.005], [0.1]])


def test_tracking_error_is_left_invariant(rng):
    g_p = se3.exp(rng.normal(size=6))
    eta = 0.1 * rng.normal(size=6)
    offset = se3.exp(rng.normal(size=6))  # moving the whole world changes nothing
    e1 = tracking_error(g_p, np.zeros(6), g_p @ se3.exp(eta), np.ones(6))
    e2 = tracking_error(offset @ g_p, np.zeros(6), offset @ g_p @ se3.exp(eta), np.ones(6))
    assert np.allclose(e1[:6], eta) and np.allclose(e2, e1) and np.allclose(e1[6:], 1.0)


@pytest.fixture(scope="module")
def short_plan():
    """Mission 3's first motion alone (20 s, an arc over a ridge)."""
    planned = plan_mission_ref("mission3")
    motion = planned.plan.motions[0]
    return Planned(planned.mission, planned.vehicle, Plan((motion,)), planned.reports[:1])


def _rhs(vehicle, sigma):
    def rhs(_t, y):
        rot = se3.quat_to_matrix(y[3:7])
        return np.concatenate((rot @ y[7:10], se3.quat_derivative(y[3:7], y[10:]),
                               dynamics.acceleration_coordinate(vehicle, rot, y[7:], sigma)))
    return rhs


def test_recorded_steps_are_physically_consistent(short_plan, lauv):
    truth = dataclasses.replace(lauv, buoyancy=lauv.buoyancy * 1.01, drag=lauv.drag * 0.7)
    result = fly(short_plan, truth, FlightSettings(control="lqr", rate_hz=10.0))
    assert result.commands.shape == (len(result.t) - 1, 6)
    for k in (0, 37, len(result.commands) - 1):
        sigma = truth.thruster_matrix @ result.commands[k]
        sol = solve_ivp(_rhs(truth, sigma), (result.t[k], result.t[k + 1]), result.states[k],
                        method="Radau", rtol=1e-10, atol=1e-12)
        assert np.allclose(sol.y[:, -1], result.states[k + 1], atol=1e-7)


def test_lqr_holds_a_vehicle_that_open_loop_loses(short_plan, lauv):
    # Centre of buoyancy 1 mm to starboard: a roll moment B * 1 mm the plan does not know.
    truth = dataclasses.replace(lauv, center_of_buoyancy=(0.0, 0.001, -0.001))
    open_loop = fly(short_plan, truth, FlightSettings(control="open"))
    closed = fly(short_plan, truth, FlightSettings(control="lqr"))
    assert open_loop.max_tracking_error["attitude_deg"] > 5.0
    assert closed.max_tracking_error["position_m"] < 0.05
    assert closed.max_tracking_error["attitude_deg"] < 2.0
    low, high = lauv.thrust_limits
    assert np.all(closed.commands >= low) and np.all(closed.commands <= high)


def test_settings_are_checked():
    """The library names its fields (issue 25: library errors name fields and values); the
    CLI shows the options they came from (test_error_lines)."""
    with pytest.raises(InputError, match="control = 'bang': expected one of open, lqr, pd"):
        FlightSettings(control="bang")
    with pytest.raises(InputError, match="rate_hz = -1: expected a positive number of Hz"):
        FlightSettings(rate_hz=-1)


SHORT = ('[mission]\nname = "short heave"\nvehicle = "lauv"\nreparameterization = "quintic"\n'
         '[start]\nposition_m = [0.0, 0.0, 1.0]\neuler_deg = [0.0, 0.0, 0.0]\n[[segment]]\n'
         'name = "down"\nmotion = "heave"\namount = 0.1\nduration_s = 4.0\n')


def _run(*args):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "geoauv", *args], capture_output=True,
                          text=True)


def test_cli_flies_a_truth_at_the_command_rate(tmp_path):
    import json

    mission = tmp_path / "short.toml"
    mission.write_text(SHORT + "[control]\nattitude_deg = 1.0\n")
    truth = tmp_path / "weak.toml"
    lauv_text = (Path(__file__).parents[1] / "src/geoauv/vehicles/lauv.toml").read_text()
    truth.write_text(lauv_text.replace("buoyancy_N = 24.987", "buoyancy_N = 25.237"))
    out = tmp_path / "run"
    proc = _run("mission", "run", str(mission), "--truth", str(truth), "--rate", "10",
                "--quantize", "--compare-open", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    info = json.loads((out / "summary.json").read_text())
    assert info["control"] == "lqr" and info["feedback"] == "truth" and info["rate_hz"] == 10
    assert info["truth_vehicle"] == "lauv" and info["flight"] == "within tolerance"
    assert set(info["final_error"]) == {"position_m", "attitude_deg", "depth_m"}
    # 1 % more buoyancy (0.25 N up): open loop rises away, closed loop holds the depth.
    assert info["open_loop"]["final_error"]["depth_m"] > 0.05
    assert info["max_tracking_error"]["depth_m"] < 0.02
    rows = (out / "controls.csv").read_text().splitlines()
    assert len(rows) == 1 + 40 and rows[1].startswith("0.0,") and rows[2].startswith("0.1,")
    # the truth has the model's motors (same limits, efficiency 1): it makes what is commanded
    table = np.loadtxt(out / "controls.csv", delimiter=",", skiprows=1)
    header = rows[0].split(",")
    u = table[:, [header.index(f"u_{k}") for k in range(1, 7)]]
    made = table[:, [header.index(f"delivered_{k}") for k in range(1, 7)]]
    assert np.array_equal(made, u)
    powers = np.loadtxt(out / "motor_commands.csv", delimiter=",", skiprows=1)[:, 1:]
    assert np.array_equal(powers, np.round(powers)) and np.abs(powers).max() <= 100
    assert len((out / "trajectory.csv").read_text().splitlines()) == 1 + 41
    for fig in ("flown.png", "tracking_error.png", "thrust_split.png"):
        assert (out / fig).stat().st_size > 10_000
    assert "flight: within tolerance" in proc.stdout and "open loop beside it" in proc.stdout


@pytest.mark.parametrize(("args", "message"), [
    (["--rate", "0", "--control", "lqr"], "--rate 0 with --control lqr: expected --control open"),
    (["--rate", "0", "--control", "open", "--disturbance-gain", "0.5"],
     "--rate 0 with --disturbance-gain 0.5: expected --control open"),
    (["--disturbance-gain", "1.5"], "--disturbance-gain: '1.5': expected a number in [0, 1]"),
    (["--tolerance", "0.05"], "--tolerance = '0.05': expected 2"),
    (["--rate", "-5"], "--rate: '-5': expected a number in [0, 1000]"),
    (["--lqr-scales", "1,1,1,1,0,1"], "LQR weight thrust_n = 0.0"),
    (["--truth", "nonexistent-vehicle"], "nonexistent-vehicle"),
])
def test_cli_flight_mistakes_are_one_line(tmp_path, capsys, args, message):
    from geoauv.cli import main

    mission = tmp_path / "short.toml"
    mission.write_text(SHORT)
    try:
        code = main(["mission", "run", str(mission), "--out", str(tmp_path / "o"), *args])
    except SystemExit as exc:  # a value argparse itself refuses
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and not (tmp_path / "o").exists()


@pytest.mark.realtime
def test_mission_fly_closed_loop_over_tcp(tmp_path, table6):
    """``mission fly --control lqr`` to the virtual LAUV: the same fields as mission run,
    measured from the truth the virtual vehicle sends."""
    import json

    from geoauv.cli import main
    from geoauv.station.headless import serve_vehicle, stop_serving
    from geoauv.station.virtual import VirtualVehicle
    from geoauv.vehicle import Vehicle

    mission = tmp_path / "short.toml"
    mission.write_text(SHORT)
    port, loop, _ = serve_vehicle(VirtualVehicle(Vehicle.load("lauv"), table6))
    out = tmp_path / "fly"
    try:
        assert main(["mission", "fly", str(mission), "--control", "lqr", "--link",
                     f"tcp://127.0.0.1:{port}", "--http", "127.0.0.1:0", "--out", str(out)]) == 0
    finally:
        stop_serving(loop)
    info = json.loads((out / "summary.json").read_text())
    assert info["control"] == "lqr" and info["feedback"] == "onboard"
    assert info["measured_from"].startswith("truth")
    assert set(info["final_error"]) == {"position_m", "attitude_deg", "depth_m"}
    assert info["final_error"]["depth_m"] < 0.05 and info["final_error"]["attitude_deg"] < 3.0


def _fly_late_link(tmp_path: Path, table6, vehicle: str, mission: Path,
                   *options: str, status: int = 0) -> dict:
    """``mission fly MISSION --control lqr --latency 0.03 --jitter 0.02 --predict OPTIONS``
    to a virtual ``vehicle`` behind a link 30 ms late with 20 ms of command jitter
    (vehicle-sim --latency/--jitter, mission run's meaning), whose exit code must be
    ``status``; the flight's summary.json."""
    import json

    from geoauv.cli import main
    from geoauv.station.headless import serve_vehicle, stop_serving
    from geoauv.station.virtual import LinkDelay, VirtualVehicle

    port, loop, _ = serve_vehicle(VirtualVehicle(Vehicle.load(vehicle), table6),
                                  delay=LinkDelay(0.03, 0.02, 1))
    out = tmp_path / "fly"
    try:
        assert main(["mission", "fly", str(mission), "--control", "lqr", "--latency", "0.03",
                     "--jitter", "0.02", "--predict", *options, "--link",
                     f"tcp://127.0.0.1:{port}", "--http", "127.0.0.1:0", "--out",
                     str(out)]) == status
    finally:
        stop_serving(loop)
    return json.loads((out / "summary.json").read_text())


@pytest.mark.realtime
def test_mission_fly_stops_when_the_vehicle_goes_quiet_and_exits_1(tmp_path, table6, capsys):
    """The virtual vehicle's server ends 1 s into the flight (after 20 motor commands): the
    link is lost (the station disarms) or, should the close not reach it, the telemetry
    stops beyond TELEMETRY_GAP_S; either way the flight stops within TELEMETRY_GAP_S of the
    end, with the reason on stdout, in summary.json and, for scripts, exit code 1 with one
    line on stderr."""
    import json
    import threading

    from geoauv.cli import main
    from geoauv.station import protocol as p
    from geoauv.station.fly import TELEMETRY_GAP_S
    from geoauv.station.headless import serve_vehicle, stop_serving
    from geoauv.station.virtual import VirtualVehicle

    mission = tmp_path / "short.toml"
    mission.write_text(SHORT)
    commands, quiet = [], threading.Event()

    def counted(seq: int, message: p.Message) -> None:
        if isinstance(message, p.Powers) and any(message.powers):
            commands.append(seq)
            if len(commands) == 20:
                quiet.set()

    port, loop, _ = serve_vehicle(VirtualVehicle(Vehicle.load("lauv"), table6),
                                  on_frame=counted)
    ender = threading.Thread(target=lambda: quiet.wait(60) and stop_serving(loop))
    ender.start()
    out = tmp_path / "fly"
    try:
        code = main(["mission", "fly", str(mission), "--control", "lqr", "--link",
                     f"tcp://127.0.0.1:{port}", "--http", "127.0.0.1:0", "--out", str(out)])
    finally:
        quiet.set()
        ender.join()
    info = json.loads((out / "summary.json").read_text())
    captured = capsys.readouterr()
    assert code == 1, captured
    why = info["stopped_why"]
    assert why == "disarmed (link lost): flight stopped, motors off" or (
        why.startswith("no telemetry for")
        and TELEMETRY_GAP_S <= float(why.split()[3]) < TELEMETRY_GAP_S + 0.5), why
    # the 20th command at 19 steps of 0.05 s, then gone: stopped no sooner, and soon after
    assert 0.95 - 0.01 < info["duration_s"] < 0.95 + TELEMETRY_GAP_S + 0.5
    assert why in captured.out
    assert captured.err.count("the flight was stopped at") == 1


@pytest.mark.realtime
def test_mission_fly_predicts_over_the_links_latency(tmp_path, table6, monkeypatch):
    """``mission fly --latency 0.03 --predict`` to the virtual LAUV behind a link 30 ms late
    with 20 ms of command jitter (vehicle-sim --latency/--jitter, mission run's meaning):
    the real-time loop calls the same predictor kernel as mission run (core/laws), over the
    measured delay -- 30 ms plus the newest frame's age, 0.6 to ~0.9 of a 50 ms step, less
    how late the step was computed (it predicts to the step's deadline) -- at nearly every
    step; the summary reports the latency, the predictor and what the
    observer learnt; the flight stays on the plan (3 deg, 5 cm)."""
    import sys

    from geoauv.core import laws

    fractions: list[float] = []
    kernel = laws.predicted_error

    def counted(obs, st, e, j, du, fraction):
        if sys._getframe(1).f_code.co_name == "command":  # Tracker.command (not the margin)
            fractions.append(fraction)
        return kernel(obs, st, e, j, du, fraction)

    monkeypatch.setattr(laws, "predicted_error", counted)
    mission = tmp_path / "short.toml"
    mission.write_text(SHORT)
    info = _fly_late_link(tmp_path, table6, "lauv", mission)
    assert (info["latency_s"], info["jitter_s"], info["predict"]) == (0.03, 0.02, True)
    assert info["learnt"]["axes"] and len(info["learnt"]["excess"]) == 6
    flown = np.array(fractions[1:])  # [0]: the warm-up's second command (t_seen 0, 1 step)
    steps = info["command_timing"]["steps"]
    assert fractions[0] == 1.0 and len(flown) >= steps - 2 > 60, (len(flown), steps)
    late = info["command_timing"]["computed"]["max_ms"] / 50.0  # a step computed late
    assert flown.min() >= 0.6 - late - 1e-9 and np.median(flown) < 1.0, (flown, late)
    assert info["final_error"]["depth_m"] < 0.05
    assert info["max_tracking_error"]["attitude_deg"] < 3.0


@pytest.mark.realtime
def test_mission_fly_learns_the_inertia_of_the_as_built_lauv_over_the_link(tmp_path, table6):
    """``mission fly --learn-inertia --lqr-scales ...`` to a virtual LAUV built as the parts
    give it (lauv-as-built: pitch inertia a tenth of the plan's model) behind a link 30 ms
    late with 20 ms of jitter, as issue 28's table flies it in simulation: the closed loop
    over the link learns roll and pitch in its Kalman filter (``learnt.filter`` in the
    summary) and stays within 3 deg and 5 cm of depth."""


    mission = tmp_path / "short.toml"
    mission.write_text(SHORT)
    info = _fly_late_link(tmp_path, table6, "lauv-as-built", mission,
                          "--lqr-scales", "0.005,2,0.05,20,0.3,10", "--learn-inertia")
    assert info["learnt"]["filter"]["axes"] == [3, 4]
    assert len(info["learnt"]["filter"]["excess_sd"]) == 2
    assert info["max_tracking_error"]["attitude_deg"] < 3.0
    assert info["max_tracking_error"]["depth_m"] < 0.05


@pytest.mark.realtime
def test_mission_fly_stops_a_closed_loop_that_has_lost_its_attitude(tmp_path, table6, capsys):
    """The station cannot know the vehicle is not its model: lauv-as-built behind a 30 ms
    link, flown with lauv's default LQR (no learning), passes the margin check on the model
    and capsizes (180 deg at most on examples/surge-15s.toml before the stop). Once the
    estimate is LOST_ATTITUDE_DEG off the plan the flight stops, motors off, says why and
    exits 1; the vehicle ends near that angle, not upside down."""

    from geoauv.station.fly import LOST_ATTITUDE_DEG

    mission = Path(__file__).resolve().parents[1] / "examples" / "surge-15s.toml"
    info = _fly_late_link(tmp_path, table6, "lauv-as-built", mission, status=1)
    assert "control lost, flight stopped" in info["stopped_why"]
    assert "the flight was stopped at" in capsys.readouterr().err
    assert info["duration_s"] < 14.0  # stopped before the 15 s plan's end
    # the truth (sent by the virtual vehicle, never used by the loop) lost it too, by about
    # as much as the estimate that stopped it (their difference: the estimate's own error)
    assert LOST_ATTITUDE_DEG - 10.0 < info["max_tracking_error"]["attitude_deg"] < 60.0


@pytest.mark.realtime
def test_mission_fly_stops_an_open_loop_that_has_lost_its_attitude(tmp_path, table6):
    """examples/surge-15s.toml's powers streamed open loop to lauv-as-built (no latency)
    capsized it (180 deg of roll at most, 2026-12-21) and were streamed to the end: the
    open loop stops at LOST_ATTITUDE_DEG off the plan too, the truth near that angle (the
    surge flown twice over, so that the stop falls within the plan however late the
    departure comes)."""
    import json

    from geoauv.cli import main
    from geoauv.station.fly import LOST_ATTITUDE_DEG
    from geoauv.station.headless import serve_vehicle, stop_serving
    from geoauv.station.virtual import VirtualVehicle

    # examples/surge-15s.toml and the same surge again: the vehicle-sim runs on the wall
    # clock, so when the unstable open loop departs varies (11.75 s and 14.4 s seen, within
    # the first surge); the second gives it room, the stop ends the flight soon after
    surges = (Path(__file__).resolve().parents[1] / "examples" / "surge-15s.toml").read_text()
    mission = tmp_path / "two-surges.toml"
    mission.write_text(surges + surges[surges.index("[[segment]]"):])
    port, loop, _ = serve_vehicle(VirtualVehicle(Vehicle.load("lauv-as-built"), table6))
    out = tmp_path / "fly"
    try:
        assert main(["mission", "fly", str(mission), "--control", "open", "--link",
                     f"tcp://127.0.0.1:{port}", "--http", "127.0.0.1:0", "--out",
                     str(out)]) == 1  # stopped
    finally:
        stop_serving(loop)
    info = json.loads((out / "summary.json").read_text())
    assert "control lost, flight stopped" in info["stopped_why"]
    assert info["duration_s"] < 29.0  # stopped before the 30 s plan's end
    assert LOST_ATTITUDE_DEG - 10.0 < info["max_tracking_error"]["attitude_deg"] < 60.0


@pytest.mark.realtime
def test_mission_fly_stops_once_the_station_disarms(tmp_path, table6):
    """One telemetry frame no sensor gives (accelerometer z = -900 counts, beyond the 10-bit
    sensor) disarms the station, which then sends heartbeats, motors off, for every command
    of the flight: the flight stops there and says why, instead of flying the rest of the
    4 s plan with the motors off and an empty stopped_why."""
    import json

    from geoauv.cli import main
    from geoauv.station.headless import serve_vehicle, stop_serving
    from geoauv.station.virtual import VirtualVehicle

    mission = tmp_path / "short.toml"
    mission.write_text(SHORT)
    sim = VirtualVehicle(Vehicle.load("lauv"), table6)
    good, driven = sim.telemetry, []

    def telemetry():  # the 50th frame (0.5 s) with the motors driven is a bad one
        frame = good()
        driven.append(any(sim.powers))
        return (dataclasses.replace(frame, accel=(0, 0, -900)) if sum(driven) == 50
                else frame)

    sim.telemetry = telemetry
    port, loop, _ = serve_vehicle(sim)
    out = tmp_path / "fly"
    try:
        assert main(["mission", "fly", str(mission), "--link", f"tcp://127.0.0.1:{port}",
                     "--http", "127.0.0.1:0", "--out", str(out)]) == 1  # stopped
    finally:
        stop_serving(loop)
    info = json.loads((out / "summary.json").read_text())
    assert info["stopped_why"] == ("disarmed (vehicle state unknown (Telemetry accel[2] = -900:"
                                   " expected within +-512)): flight stopped, motors off")
    assert info["duration_s"] < 2.0  # the bad frame came 0.5 s after the motors started


def _fly_beside_another_station(tmp_path: Path, table6, claim_after: int | None) -> tuple:
    """``mission fly SHORT`` to a virtual LAUV that a second connection claims (Claim, then
    silence: a station --take-over with no page) before the flight (``claim_after`` None) or
    once the motors have been driven for ``claim_after`` telemetry frames; (exit code, the
    summary)."""
    import json
    import socket

    from geoauv.cli import main
    from geoauv.station import protocol as p
    from geoauv.station.headless import serve_vehicle, stop_serving
    from geoauv.station.virtual import VirtualVehicle

    mission = tmp_path / "short.toml"
    mission.write_text(SHORT)
    sim = VirtualVehicle(Vehicle.load("lauv"), table6)
    good, driven = sim.telemetry, []
    port, loop, _ = serve_vehicle(sim)
    other = socket.create_connection(("127.0.0.1", port))
    claim = p.Sequencer().frame(p.Claim(0))

    def telemetry():
        driven.append(any(sim.powers))
        if sum(driven) == claim_after and driven[-1]:
            other.sendall(claim)
        return good()

    sim.telemetry = telemetry
    if claim_after is None:
        other.sendall(claim)
    out = tmp_path / "fly"
    try:
        code = main(["mission", "fly", str(mission), "--link", f"tcp://127.0.0.1:{port}",
                     "--http", "127.0.0.1:0", "--out", str(out)])
    finally:
        other.close()
        stop_serving(loop)
    return code, json.loads((out / "summary.json").read_text())


@pytest.mark.realtime
def test_mission_fly_stops_once_another_station_takes_command(tmp_path, table6):
    """A second station takes the virtual vehicle (Claim) 0.5 s into the motors and sends
    nothing: the vehicle drops mission fly's commands, its watchdog stops the motors and the
    positively buoyant LAUV rises (it reached the surface from 1 m on the 4 s plan before).
    The flight stops once the newest command the vehicle echoes is ECHO_AGE_S old (the link
    has no latency here) and says so; the vehicle is then still near its 1 m."""
    from geoauv.station.fly import ECHO_AGE_S

    code, info = _fly_beside_another_station(tmp_path, table6, claim_after=50)
    assert code == 1  # stopped
    assert info["stopped_why"].startswith("the vehicle takes none of this station's commands")
    assert "another station commands it (close it, or fly with --take-over)" in info[
        "stopped_why"]
    # driven 0.5 s, then ECHO_AGE_S without its commands taken (to a couple of 50 ms steps:
    # the last telemetry sample and the step that stops)
    assert 0.5 + ECHO_AGE_S - 0.1 < info["duration_s"] < 0.5 + ECHO_AGE_S + 0.5


@pytest.mark.realtime
def test_mission_fly_stops_when_another_station_commands_from_the_start(tmp_path, table6):
    """Another station commands the vehicle before the flight: it takes none of mission
    fly's commands, and the flight stops ECHO_AGE_S after its first; the virtual vehicle,
    held at its start until it takes a command, never moved."""
    from geoauv.station.fly import ECHO_AGE_S

    code, info = _fly_beside_another_station(tmp_path, table6, claim_after=None)
    assert code == 1  # stopped
    assert info["stopped_why"].startswith("the vehicle takes none of this station's commands")
    assert ECHO_AGE_S - 0.1 < info["duration_s"] < ECHO_AGE_S + 0.5
    flown = np.genfromtxt(tmp_path / "fly" / "flight.csv", delimiter=",", names=True)
    assert np.all(flown["z"] == 1.0)  # held where it started (vehicle-sim's 1 m): not driven


def test_mission_fly_refuses_before_the_flight(tmp_path, capsys):
    """A latency beyond the plan's delay margin (0.5 s on lauv), the predictor under PD and
    an identified vehicle without LQR: one line each, exit 2, nothing written, before the link
    is used (no vehicle listens)."""
    from geoauv.cli import main
    from geoauv.station.headless import free_port

    mission = tmp_path / "short.toml"
    mission.write_text(SHORT)
    link = f"tcp://127.0.0.1:{free_port()}"
    for extra, message in ((["--control", "lqr", "--latency", "0.5"], "delay margin"),
                           (["--control", "pd", "--predict"], "--predict"),
                           (["--control", "open", "--identified", "lauv-as-built"],
                            "--identified"),
                           (["--control", "pd", "--identified", "lauv-as-built"],
                            "identified vehicle is for LQR"),
                           (["--control", "lqr", "--identified", "bluerov2-heavy"],
                            "expected an identification of lauv"),
                           (["--control", "open", "--margin-gains"], "--margin-gains"),
                           (["--control", "open", "--learn-inertia"], "--learn-inertia"),
                           (["--control", "pd", "--learn-inertia"],
                            "learns the inertia for LQR"),
                           (["--control", "pd", "--lqr-scales", "0.005,2,0.05,20,0.3,10"],
                            "--lqr-scales")):
        out = tmp_path / "fly"
        assert main(["mission", "fly", str(mission), *extra, "--link", link, "--http",
                     "127.0.0.1:0", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err
        assert not out.exists()


def test_whole_powers_average_to_the_wanted_thrust(lauv):
    # Error diffusion: the carried error stays bounded, so the mean thrust of N whole powers
    # is the target within (largest step of the curve) / N -- also below the dead band.
    from geoauv.allocation import dithered_powers

    motor = lauv.thrusters[4].motor
    for target in (0.3, 0.01, -0.7):
        powers = dithered_powers(motor.curve_power, motor.curve_thrust, np.full(400, target))
        thrust = np.interp(powers, motor.curve_power, motor.curve_thrust)
        assert np.all(powers == np.round(powers)) and np.abs(powers).max() <= 100
        assert abs(thrust.mean() - target) < 0.05 / 400


@pytest.mark.parametrize("control", ["open", "lqr"])
def test_a_flight_that_reaches_the_surface_stops_there(control):
    """The model has no free surface: a truth 20 N more buoyant than the plan's vehicle rises
    from 1 m and must stop at the first command step that ends above z = 0, and say so."""
    planned = plan_mission_ref("mission1")
    truth = dataclasses.replace(planned.vehicle, buoyancy=planned.vehicle.buoyancy + 20.0)
    result = fly(planned, truth, FlightSettings(control=control, rate_hz=20.0))
    assert result.surfaced
    assert result.t[-1] < planned.plan.duration - 1.0
    assert np.all(result.states[:-1, 2] >= -1e-6) and result.states[-1, 2] < -1e-6
    assert len(result.commands) == len(result.t) - 1 == len(result.saturated)
    # the final error is against the planned end, which the flight never reached
    end = planned.plan.motions[-1].end[:3, 3]
    assert result.final_error["position_m"] == pytest.approx(
        np.linalg.norm(result.states[-1, :3] - end), rel=1e-9)


def test_figures_draw_an_open_loop_flight_that_ended_at_the_surface(tmp_path):
    """--compare-open beside a full flight, when the open loop stopped early at the surface
    (the main job's case): the figure is drawn, the shorter flight up to where it ended."""
    from geoauv.control.figures import plot_flown
    from geoauv.runner import fly_at_rate

    planned = plan_mission_ref("mission1")
    buoyant = dataclasses.replace(planned.vehicle, buoyancy=planned.vehicle.buoyancy + 20.0)
    flight = fly_at_rate(planned, settings=FlightSettings(control="lqr"))
    compare = fly_at_rate(planned, buoyant, FlightSettings(control="open"))
    assert compare.surfaced and len(compare.t) < len(flight.t)
    path = plot_flown(flight, tmp_path / "flown.png", compare)
    assert path.stat().st_size > 10_000


def test_onboard_costs_weigh_depth_not_the_unmeasured_horizontal():
    """Q_k on the body-axis error weighs an inertial depth offset by the position scale and
    a horizontal one by the open-loop scale, whatever the plan's attitude (by hand: a
    pose error eta_t = R_p^T dr costs dr^T diag(1/h^2, 1/h^2, 1/s^2) dr)."""
    from geoauv.control.lqr import OPEN_LOOP_HORIZONTAL, Weights, horizontal_open_loop_costs

    w = Weights(position_m=0.02, velocity_m_s=0.1)
    rot = se3.euler_to_matrix(np.radians([10.0, 45.0, 120.0]))
    q = horizontal_open_loop_costs(w, rot[None])[0]
    for dr, scale in (((0, 0, 0.01), w.position_m), ((0.01, 0, 0), OPEN_LOOP_HORIZONTAL),
                      ((0, 0.01, 0), OPEN_LOOP_HORIZONTAL)):
        e = np.zeros(12)
        e[:3] = rot.T @ np.array(dr)
        assert e @ q @ e == pytest.approx((0.01 / scale) ** 2)
        e = np.zeros(12)
        e[6:9] = rot.T @ np.array(dr)
        expected = (0.01 / (w.velocity_m_s if scale == w.position_m else scale)) ** 2
        assert e @ q @ e == pytest.approx(expected)
    assert np.allclose(q[3:6, 3:6], w.state_cost()[3:6, 3:6])


def test_the_filter_integrates_a_measured_heading_rate_the_model_would_damp(lauv):
    """Strapdown on the gyro's axis: a vehicle turning 0.1 rad/s faster than the plan (the
    gyro says so, gravity level) reaches a heading error of 0.1 rad/s x 2 s = 0.2 rad by
    hand, although the model's yaw drag (8, on j3 = 0.0178) would damp that rate in ms."""
    from geoauv.control.lqr import linear_models
    from geoauv.control.observer import ErrorObserver
    from geoauv.vehicle import GRAVITY

    dt, steps, rate = 0.05, 40, 0.1
    xi_p = np.r_[0, 0, 0, 0, 0, 0.3]  # the plan turns at 0.3 rad/s
    a_all, b_all, _ = linear_models(lauv, np.repeat(np.eye(3)[None], steps, 0),
                                 np.repeat(xi_p[None], steps, 0), dt)
    obs = ErrorObserver(a_all, b_all, "gyro1", dt)
    level = np.r_[0.0, 0.0, -GRAVITY]
    plan_pose = se3.pose_matrix([0, 0, 1.0], np.eye(3))
    obs.correct(plan_pose, xi_p, 1.0, np.r_[0, 0, 0.3 + rate], level)
    for k in range(steps):
        obs.predict(k, np.zeros(6), None, xi_p[3:])
        e = obs.correct(plan_pose, xi_p, 1.0, np.r_[0, 0, 0.3 + rate], level)
    assert e[11] == pytest.approx(rate, rel=0.02)
    assert e[5] == pytest.approx(rate * steps * dt, rel=0.05)


def test_tilt_rates_give_the_body_roll_rate():
    """A vehicle rolling at 0.2 rad/s, level otherwise: Omega_1 = phi_dot = 0.2 by hand
    (zyx Euler at zero pitch and yaw), once the 0.2 s filter has settled."""
    from geoauv.sensing.onboard import TiltRates

    rates = TiltRates()
    for j in range(300):
        t = j / 100.0
        rates.update(t, se3.euler_to_matrix([0.2 * t, 0.0, 0.0]), 1.0)
    assert rates.omega == pytest.approx([0.2, 0.0, 0.0], abs=1e-3)
    assert rates.depth_rate == pytest.approx(0.0, abs=1e-12)


def test_controls_csv_records_what_a_weak_motor_made(tmp_path):
    """Thruster 5 at efficiency 0.95 on the flown vehicle: controls.csv's delivered_5 is
    0.95 u_5 (within the limits), the others equal u (by hand)."""
    from geoauv.runner import fly_at_rate, write_outputs

    planned = plan_mission_ref("mission3")  # its turns use thruster 5
    weak = tuple(dataclasses.replace(t, efficiency=0.95) if k == 4 else t
                 for k, t in enumerate(planned.vehicle.thrusters))
    truth = dataclasses.replace(planned.vehicle, thrusters=weak)
    write_outputs(fly_at_rate(planned, truth, FlightSettings()), tmp_path / "out",
                  figures=False)
    rows = (tmp_path / "out" / "controls.csv").read_text().splitlines()
    header, table = rows[0].split(","), np.loadtxt(rows[1:], delimiter=",")
    u = table[:, [header.index(f"u_{k}") for k in range(1, 7)]]
    made = table[:, [header.index(f"delivered_{k}") for k in range(1, 7)]]
    scale = np.array([1, 1, 1, 1, 0.95, 1])
    assert made == pytest.approx(u * scale, abs=1e-12)
    assert np.abs(u[:, 4]).max() > 0.1  # the weak motor was used


def test_delay_margin_radius_of_a_decoupled_loop_by_hand():
    """margin._radius on 12 decoupled scalar loops x+ = a x + b u, u = -k x(s - lag), one
    sample a step: without lag the pole is a - b k; with one sample of lag
    z^2 - a z + b k = 0, roots (a +- sqrt(a^2 - 4 b k)) / 2 (by hand)."""
    from geoauv.control.margin import _radius

    a, b, k = 0.95, 0.5, 0.9
    ad, bd, gain = a * np.eye(12), b * np.eye(12), k * np.eye(12)
    assert _radius(ad, bd, gain, 1, 0) == pytest.approx(abs(a - b * k), rel=1e-12)
    roots = np.roots([1.0, -a, b * k])
    assert _radius(ad, bd, gain, 1, 1) == pytest.approx(np.abs(roots).max(), rel=1e-9)
    assert np.abs(roots).max() > 0.6 > abs(a - b * k)  # the lag moved the pole outwards


def test_a_latency_beyond_the_delay_margin_is_refused_before_the_flight(tmp_path, capsys):
    """mission run with LQR on lauv-as-built and 30 ms of latency: one line naming the
    latency and the margin, exit 2, nothing written (the flight is not flown)."""
    from geoauv.cli import main

    out = tmp_path / "run"
    assert main(["mission", "run", "mission1", "--truth", "lauv-as-built", "--latency", "0.03",
                 "--out", str(out), "--no-figures"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--latency 0.03: beyond" in err[0] and "delay margin" in err[0]
    assert not out.exists()


def test_mission_fly_builds_its_lqr_on_the_identified_vehicle(tmp_path):
    """mission fly --identified: the closed loop's tracker (the one the link flies) predicts
    with the identified vehicle and keeps its pitch responsiveness 0.2213 / 0.0224 - 1 (the
    two files' inertias) off the yaw gyro's axis."""
    from geoauv.runner import plan_mission_ref
    from geoauv.station.mission_flight import Law, Serving, Timing, _controller
    from geoauv.vehicle import Vehicle

    mission = tmp_path / "short.toml"
    mission.write_text(SHORT)
    identified = Vehicle.load("lauv-as-built")
    tracker, _ = _controller(plan_mission_ref(str(mission)), "lqr",
                             Serving("127.0.0.1", 0, "tcp://127.0.0.1:1"), Timing(),
                             Law(identified))
    assert tracker.estimator is identified
    assert tracker.settings.identified is identified
    assert tracker.disturbance.given[4] == pytest.approx(0.2213 / 0.0224 - 1, rel=1e-12)


def _learning_filter(lauv, seed=3):
    """A gyro1 filter that learns the pitch responsiveness, with a random joint covariance
    of (e, c, s) (symmetric positive definite) and a random estimate."""
    from geoauv.control.observer import ErrorObserver

    rng = np.random.default_rng(seed)
    steps, dt = 3, 0.05
    a_all, b_all, _ = linear_models(lauv, np.repeat(np.eye(3)[None], steps, 0),
                                    np.zeros((steps, 6)), dt)
    obs = ErrorObserver(a_all, b_all, "gyro1", dt, learn=True)
    root = rng.standard_normal((18, 18)) * 0.05
    full = root @ root.T + 1e-3 * np.eye(18)
    # roll's and yaw's (c, s) rows and columns zero: known exactly, as on an axis not
    # learnt (gyro1 learns roll too; this special case keeps the check to pitch's)
    full[12:, :12][[0, 2, 3, 5]] = 0.0
    full[:12, 12:][:, [0, 2, 3, 5]] = 0.0
    full[12:, 12:][[0, 2, 3, 5]] = 0.0
    full[12:, 12:][:, [0, 2, 3, 5]] = 0.0
    st = obs.state
    st.p[:] = full[:12, :12]
    st.p_xc[:] = full[:12, 12:]
    st.p_cc[:] = full[12:, 12:]
    st.x[:] = rng.standard_normal(12) * 0.01
    st.x[3:6] = 0.0  # level: the gravity reading's row is hat(e3)
    st.excess[:] = [0.0, 4.0, 0.0, 0.0, 0.5, 0.0]
    return obs, full, a_all, b_all, dt


def test_the_filters_learnt_pitch_response_by_the_dense_augmented_filter(lauv):
    """A prediction and a correction of the filter that learns pitch's c and s (the blocks
    P_xx, P_xc, P_cc of :func:`geoauv.core.kalman._responsive` and ``_correct_excess``)
    against the textbook extended Kalman filter on the dense 18-state (e, c, s), written
    here from its definition: x' = F x with the pitch rate and attitude pushed by
    c w + s v (and half of it times dt), P' = F P F^T + Q; then K = P C^T (C P C^T + R)^-1
    with C reading e alone, x += K y, P -= K C P."""
    from geoauv.core import lie
    from geoauv.vehicle import GRAVITY

    obs, full, a_all, b_all, dt = _learning_filter(lauv)
    st, kal = obs.state, obs.models
    x0 = np.concatenate((st.x, st.excess))
    du = np.r_[0.1, -0.2, 0.05, 0.0, 0.3, -0.1]
    w, drag = np.r_[0.0, 0.02, 0.0], np.r_[0.0, -0.4, 0.0]
    # F: the linear model, with yaw strapdown (level plan, no plan rate) and pitch pushed
    a = a_all[1].copy()
    a[11], a[5] = np.eye(12)[11], np.eye(12)[5] + dt * np.eye(12)[11]
    e = a_all[1] @ x0[:12] + b_all[1] @ du
    e[5], e[11] = x0[5] + dt * x0[11], x0[11]
    c, s, v = x0[13], x0[16], drag[1]
    e[10] += c * w[1] + s * v
    e[4] += 0.5 * dt * (c * w[1] + s * v)
    f = np.eye(18)
    f[:12, :12] = a
    f[10, 13], f[10, 16], f[4, 13], f[4, 16] = w[1], v, 0.5 * dt * w[1], 0.5 * dt * v
    q = np.zeros((18, 18))
    q[:12, :12] = kal.process
    q[13, 13] = kal.excess_walk
    q[12, 12] = kal.excess_walk * kal.learn[0]
    predicted = f @ full @ f.T + q
    obs.predict(1, du, None, np.zeros(3), w, drag)
    assert np.allclose(st.x, e, atol=1e-15)
    assert np.allclose(st.p, predicted[:12, :12], atol=1e-14)
    assert np.allclose(st.p_xc, predicted[:12, 12:], atol=1e-14)
    assert np.allclose(st.p_cc, predicted[12:, 12:], atol=1e-14)
    # the correction: gravity slightly pitched, depth and a yaw rate off
    plan_pose = se3.pose_matrix([0, 0, 1.0], np.eye(3))
    x = np.concatenate((st.x, st.excess))
    force = np.r_[GRAVITY * 0.01, 0.0, -GRAVITY]
    depth, rate = 1.004, np.r_[0.0, 0.0, 0.02]
    k_est = lie.rotation_exp(x[3:6]).T @ np.r_[0.0, 0.0, 1.0]
    cm = np.zeros((5, 18))
    cm[:3, 3:6] = se3.hat3(k_est)
    cm[3, :3] = plan_pose[2, :3]
    cm[4, 11] = 1.0
    g = force / np.linalg.norm(force)
    y = np.r_[-g - k_est, depth - 1.0 - x[2], rate[2] - x[11]]
    r = np.diag(np.square(np.r_[[kal.sd[0]] * 3, kal.sd[1], kal.sd[2]]))
    gain = predicted @ cm.T @ np.linalg.inv(cm @ predicted @ cm.T + r)
    corrected = predicted - gain @ cm @ predicted
    obs.correct(plan_pose, np.zeros(6), depth, rate, force)
    assert np.allclose(np.r_[st.x, st.excess], x + gain @ y, atol=1e-13)
    assert st.excess[4] != pytest.approx(x[16])  # the reading moved the drag share
    assert np.allclose(st.p, corrected[:12, :12], atol=1e-13)
    assert np.allclose(st.p_xc, corrected[:12, 12:], atol=1e-13)
    assert np.allclose(st.p_cc, corrected[12:, 12:], atol=1e-13)


def test_the_learning_filter_reads_the_tilt_with_the_accelerometers_own_noise(lauv):
    """The filter that learns c and s weighs the direction of gravity k = -f/|f| with the
    accelerometer's own noise (a biased noise model let c soak up the loop's errors,
    docs/control.md): the spread of k's level components read by the sensor model (one
    count of noise, whole counts; a tilt of a random fraction of a count, so the rounding
    is uniform) against the filter's sd. The filter without learning keeps its own."""
    from geoauv.control.observer import GRAVITY_DIRECTION_SD, ErrorObserver
    from geoauv.sensing.models import COUNTS_PER_G, SensorModel
    from geoauv.vehicle import GRAVITY

    rng = np.random.default_rng(4)
    sensor = SensorModel(rng=np.random.default_rng(5))
    errors = []
    for _ in range(20000):
        tilt = rng.uniform(-1.0, 1.0, 2) / COUNTS_PER_G
        force = GRAVITY * np.r_[tilt, -1.0] / np.linalg.norm(np.r_[tilt, -1.0])
        read = np.array(sensor.accel_counts(force), float)
        errors.append((-read / np.linalg.norm(read) + force / GRAVITY)[:2])
    spread = float(np.std(errors))
    a_all, b_all, _ = linear_models(lauv, np.eye(3)[None], np.zeros((1, 6)), 0.05)
    learning = ErrorObserver(a_all, b_all, "gyro1", 0.05, learn=True).models
    assert learning.sd[0] == pytest.approx(spread, rel=0.02)
    assert ErrorObserver(a_all, b_all, "gyro1", 0.05).models.sd[0] == GRAVITY_DIRECTION_SD


def test_learning_the_inertia_is_for_the_onboard_filter_without_an_identification():
    """``learn_inertia`` on the truth feedback (no filter), beside an identified vehicle
    (whose inertia the filter already predicts with) or with the three-axis IMU (whose gyro
    measures the pitch rate: the filter would learn nothing, silently) is refused, naming
    the field."""
    with pytest.raises(InputError) as err:
        FlightSettings(feedback="truth", learn_inertia=True)
    assert err.value.field == "learn_inertia"
    with pytest.raises(InputError) as err:
        FlightSettings(feedback="onboard", learn_inertia=True,
                       identified=Vehicle.load("lauv-as-built"))
    assert err.value.field == "learn_inertia"
    with pytest.raises(InputError, match="imu3") as err:
        FlightSettings(feedback="onboard", imu="imu3", learn_inertia=True)
    assert err.value.field == "learn_inertia"


def test_mission_fly_chooses_its_gains_from_the_margin_as_mission_run(tmp_path):
    """mission fly --margin-gains: the closed loop's tracker is the one mission run's
    --margin-gains flies (control/flight.margin_tracker through checked_tracker, the same
    settings: 20 Hz, quantised, onboard, the link's latency and jitter), its scales said in
    one line before the link is used; without the option the given scales."""
    from dataclasses import replace

    from geoauv.control.flight import SOFTENING, FlightSettings, margin_tracker
    from geoauv.runner import plan_mission_ref
    from geoauv.station.mission_flight import Law, Serving, Timing, _controller

    mission = tmp_path / "short.toml"
    mission.write_text(SHORT)
    planned = plan_mission_ref(str(mission))
    said: list[str] = []
    serving = Serving("127.0.0.1", 0, "tcp://127.0.0.1:1", say=said.append)
    timing = Timing(0.03, 0.02, True)  # 50 ms to cover: the given scales' margin does not
    tracker, _ = _controller(planned, "lqr", serving, timing, Law(margin_gains=True))
    settings = FlightSettings(control="lqr", feedback="onboard", rate_hz=20.0, quantize=True,
                              latency_s=0.03, jitter_s=0.02, predict=True, margin_gains=True)
    chosen = margin_tracker(planned, settings, planned.vehicle).settings.weights
    given = FlightSettings().weights
    factor = chosen.attitude_deg / given.attitude_deg
    assert tracker.settings.weights == chosen and factor in SOFTENING and factor > 1.0
    assert chosen == replace(given, attitude_deg=given.attitude_deg * factor,
                             rate_deg_s=given.rate_deg_s * factor)
    assert said == [f"LQR scales from the delay margin: attitude {chosen.attitude_deg:g} deg, "
                    f"rate {chosen.rate_deg_s:g} deg/s (the stiffest whose margin covers the "
                    "latency and the jitter)"]
    plain, _ = _controller(planned, "lqr", serving, timing)
    assert plain.settings.weights == given


def test_the_drag_share_is_learnt_from_the_plans_own_rates(lauv):
    """kalman.responses' drag regressor v is what lauv's pitch drag (D 4 kg m^2, G 0.2213
    kg m^2 in lauv.toml) takes off the plan's pitch rate q_p over a step, dt D q_p^2 / G
    (by hand: 0.05 x 4 x 0.1^2 / 0.2213 = 9.0375e-3 rad/s), whatever the error's own rate
    (the estimate's error must not enter the regressor: errors in the variables); u, the
    rest of what the drag took off, is the damping of the error's rate that the learning
    filter gives back, so u + v is the pitch rate lost to the drag over the step by the
    exact solution of q' = -D q |q| / G from q0 = q_p + dq: q0 - q0 / (1 + D q0 dt / G)."""
    from geoauv.core import kalman
    from geoauv.core.rigid_body import of_vehicle

    body, dt, q_p = of_vehicle(lauv), 0.05, 0.1
    twist = np.r_[0.0, 0.0, 0.0, 0.0, q_p, 0.0]
    start = (se3.pose_matrix([0, 0, 1.0], np.eye(3)), twist)
    end = (se3.pose_matrix([0, 0, 1.0], se3.rot_y(q_p * dt)), twist)
    sigma = np.r_[0.0, 0.0, lauv.buoyancy - lauv.weight, 0.0, 0.0, 0.0]  # trimmed heave
    for dq in (0.0, 0.05, -0.08):
        e = np.zeros(12)
        e[10] = dq
        prior, out = np.empty(12), np.empty(9)
        assert kalman.propagate(body, sigma, e, start, end, dt, prior)
        assert kalman.responses(body, sigma, e, start, end, dt, prior, out)
        assert out[4] == pytest.approx(0.05 * 4.0 * 0.1 ** 2 / 0.2213, rel=1e-12)
        q0 = q_p + dq
        lost = q0 - q0 / (1.0 + 4.0 * abs(q0) * dt / 0.2213)
        assert out[4] + out[7] == pytest.approx(lost, rel=5e-4)
        assert out[3] == out[5] == 0.0  # no plan rate about roll and yaw
