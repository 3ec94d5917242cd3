"""The flown (truth) vehicle's actuators and sensors in a command-rate flight (issue 13):
its own thrust limits, the commands' jitter, the feedback noise, the sensors' biases.

Every recorded step is checked against an independent integration: scipy's DOP853 of the
truth vehicle's equations (GEOAUV_REFERENCE=1) under the thrust the step should have
delivered, from the recorded state.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from geoauv import Vehicle, se3
from geoauv.control.flight import FlightSettings, fly
from geoauv.errors import InputError
from geoauv.runner import plan_mission_ref
from geoauv.sensing.onboard import OnboardSensors, SensorErrors, sensor_errors
from geoauv.simulate import Tolerance, integrate
from geoauv.station.virtual import SensorModel
from geoauv.vehicle import GRAVITY
from tests.test_core import _reference

WEAK = 0.4  # the truth's thrusters reach 40 % of the model's limits (the plan needs 58 %)


SHORT = """[mission]
name = "short"
description = "Surge 0.3 m at 1 m depth in 8 s"
vehicle = "lauv"
reparameterization = "cubic"

[start]
position_m = [0.0, 0.0, 1.0]
euler_deg = [0.0, 0.0, 0.0]

[[segment]]
name = "surge"
motion = "surge"
amount = 0.3
duration_s = 8.0
"""


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    """A short mission (160 steps at 20 Hz)."""
    path = tmp_path_factory.mktemp("m") / "short.toml"
    path.write_text(SHORT)
    return plan_mission_ref(str(path))


def _weak(vehicle: Vehicle, factor: float) -> Vehicle:
    """The vehicle with every motor's limits scaled by ``factor``."""
    return replace(vehicle, thrusters=tuple(
        replace(t, motor=replace(t.motor, max_thrust=factor * t.motor.max_thrust,
                                 min_thrust=factor * t.motor.min_thrust))
        for t in vehicle.thrusters))


def _step(monkeypatch, truth: Vehicle, y, pieces) -> np.ndarray:
    """scipy's integration of the truth from y over pieces (t0, t1, thrusts u) in turn."""
    def run():
        state = np.asarray(y, float)
        for t0, t1, u in pieces:
            sigma = truth.thruster_matrix @ np.asarray(u, float)
            state = integrate(truth, lambda _t, s=sigma: s, state, (t0, t1), [t1],
                              Tolerance(1e-11, 1e-14)).state()
        return state
    return _reference(monkeypatch, run)


def test_truth_delivers_within_its_own_limits_and_flies_differently(planned, monkeypatch):
    weak = _weak(planned.vehicle, WEAK)
    nominal = fly(planned, planned.vehicle, FlightSettings())
    flown = fly(planned, weak, FlightSettings())
    low, high = weak.thrust_limits
    assert np.all(flown.delivered <= high) and np.all(flown.delivered >= low)
    assert np.abs(flown.commands).max() > WEAK * 1.2 * 1.01  # it asked for more than it has
    np.testing.assert_array_equal(flown.delivered, np.clip(flown.commands, low, high))
    assert flown.saturated_fraction > nominal.saturated_fraction == 0.0
    # the LAUV floats (B - W = 2.7 N): four vertical thrusters at 0.48 N cannot hold it down
    assert flown.surfaced and not nominal.surfaced
    assert np.abs(flown.states - nominal.states[:len(flown.states)]).max() > 1e-3
    # a saturated step reaches the next state under the clipped thrust, not the command
    k = int(np.argmax(np.abs(flown.commands - flown.delivered).max(axis=1)))
    t0, t1 = flown.t[k], flown.t[k + 1]
    clipped = _step(monkeypatch, weak, flown.states[k], [(t0, t1, flown.delivered[k])])
    asked = _step(monkeypatch, weak, flown.states[k], [(t0, t1, flown.commands[k])])
    assert np.abs(clipped - flown.states[k + 1]).max() <= 1e-8
    assert np.abs(asked - flown.states[k + 1]).max() > 1e-6


def test_jittered_commands_arrive_late_within_their_step(planned, monkeypatch):
    """Each command arrives d_k = min(jitter U_k, dt) after its step begins, U_k the k-th
    uniform of SeedSequence(seed, spawn_key=(1,)); the previous thrust is held until then."""
    settings = FlightSettings(jitter_s=0.03, seed=4)
    flown = fly(planned, planned.vehicle, settings)
    dt = 0.05
    rng = np.random.default_rng(np.random.SeedSequence(4, spawn_key=(1,)))
    delays = np.minimum(0.03 * rng.random(len(flown.commands)), dt)
    assert 0.0 < delays.min() and delays.max() < 0.03
    for k in (0, 1, 60, 150):
        t0, t1 = flown.t[k], flown.t[k + 1]
        before = flown.delivered[k - 1] if k else np.zeros(6)
        want = _step(monkeypatch, planned.vehicle, flown.states[k],
                     [(t0, t0 + delays[k], before), (t0 + delays[k], t1, flown.delivered[k])])
        on_time = _step(monkeypatch, planned.vehicle, flown.states[k],
                        [(t0, t1, flown.delivered[k])])
        assert np.abs(want - flown.states[k + 1]).max() <= 1e-8
        if k:
            assert np.abs(on_time - flown.states[k + 1]).max() > 1e-9
    still = fly(planned, planned.vehicle, FlightSettings(seed=4))
    assert np.abs(still.states - flown.states).max() > 1e-4


def test_compiled_and_reference_loops_agree_on_the_truth_side_models(planned, monkeypatch):
    """Own limits, jitter and feedback noise: the compiled loop and the Python loop with
    scipy's integrator, over a whole flight."""
    weak = _weak(planned.vehicle, WEAK)
    settings = FlightSettings(jitter_s=0.02, noise=(0.002, 0.1), seed=9)

    def run():
        return fly(planned, weak, settings)

    fast, ref = run(), _reference(monkeypatch, run)
    assert np.abs(fast.states - ref.states).max() <= 1e-9
    assert np.abs(fast.commands - ref.commands).max() <= 1e-9
    assert np.abs(fast.delivered - ref.delivered).max() <= 1e-9
    assert np.array_equal(fast.saturated, ref.saturated)
    quiet = fly(planned, weak, replace(settings, noise=(0.0, 0.0)))
    assert np.abs(quiet.commands - fast.commands).max() > 1e-3  # the noise reached the loop


def test_sensor_biases_offset_the_depth_and_the_tilt():
    """At rest at 2 m, level: a depth sensor reading 981 Pa high gives 0.1 m more depth
    (981 / (1000 g)); an accelerometer bias of -200 sin 5 deg counts on y reads a_y = -17
    (whole counts) and tilts the roll estimate to atan2(-a_y, -a_z) = atan2(17, 200)."""
    bias_y = -200 * np.sin(np.radians(5.0))
    errors = SensorErrors(gyro_noise_deg_s=0.0, accel_noise_counts=0.0, pressure_noise_pa=0.0,
                          accel_bias_counts=(0.0, bias_y, 0.0),
                          pressure_bias_pa=0.1 * 1000.0 * GRAVITY)
    model = errors.model(np.random.default_rng(0))
    sensors = OnboardSensors("gyro1", model, 0.0, errors)
    state = np.r_[0.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, np.zeros(6)]
    for j in range(150):
        sensors.update(j / 100.0, state, np.zeros(3))
    rot, depth, _ = sensors.measurement()
    assert depth == pytest.approx(2.1, abs=0.002)  # the 20 Pa (2 mm) resolution
    roll = np.degrees(se3.matrix_to_euler(rot)[0])
    assert roll == pytest.approx(np.degrees(np.arctan2(17, 200)), abs=1e-9)
    plain = OnboardSensors("gyro1", SensorErrors(pressure_noise_pa=0.0).model(
        np.random.default_rng(0)), 0.0)
    plain.update(0.0, state, np.zeros(3))
    assert plain.measurement()[1] == pytest.approx(2.0, abs=0.002)


def test_sensors_table_of_a_vehicle_file(tmp_path):
    base = Path(Vehicle.load("lauv").path).read_text()
    good = tmp_path / "v.toml"
    good.write_text(base + "\n[sensors]\ngyro_noise_deg_s = 0.5\npressure_bias_pa = -30\n"
                    "accel_bias_counts = [1, 2, 3]\n")
    assert Vehicle.load(good).name == "lauv"
    errors = sensor_errors(good)
    assert errors == SensorErrors(gyro_noise_deg_s=0.5, pressure_bias_pa=-30.0,
                                  accel_bias_counts=(1.0, 2.0, 3.0))
    assert sensor_errors("lauv") == SensorErrors() == sensor_errors(None)
    assert SensorErrors().gyro_bias_deg_s == SensorModel().gyro_bias
    bad = tmp_path / "bad.toml"
    bad.write_text(base + "\n[sensors]\ngyro_noise_deg_s = -1\n")
    with pytest.raises(InputError, match="sensors.gyro_noise_deg_s"):
        sensor_errors(bad)


def test_truth_limits_and_jitter_in_the_python_loop_of_onboard_feedback(planned):
    """Onboard feedback flies in the Python loop: it too delivers within the truth's limits."""
    weak = _weak(planned.vehicle, WEAK)
    flown = fly(planned, weak, FlightSettings(feedback="onboard", jitter_s=0.02))
    low, high = weak.thrust_limits
    np.testing.assert_array_equal(flown.delivered, np.clip(flown.commands, low, high))
    assert np.any(flown.delivered != flown.commands)
