"""geoauv robust: uncertainty files, sampled truths, reproducibility across schedulers."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from geoauv import Vehicle
from geoauv.cli import main
from geoauv.control.lqr import Weights
from geoauv.identify.project import _uncertainty_tables
from geoauv.output import OutputFolder
from geoauv.robust import FlightOptions, Job, run_robust
from geoauv.robust.flights import flight_settings, nominal_flight, outcome
from geoauv.robust.montecarlo import context, run, truth_of
from geoauv.robust.report import write_samples
from geoauv.robust.uncertainty import (
    load_uncertainty,
    sample_truth,
    uncertainty_of_vehicle,
)
from geoauv.sensing.onboard import SensorErrors
from geoauv.tomlwrite import dumps

SHIPPED = Path(__file__).resolve().parents[1] / "vehicles" / "lauv-uncertainty.toml"
SMALL = """
[parameter."drag.D1"]
distribution = "normal"
sigma = 0.1
scale = "relative"

[parameter."metric.j2"]
distribution = "uniform"
range = [-1.0, 0.0]
scale = "log10"

[parameter."thruster.efficiency"]
distribution = "uniform"
range = [-0.2, 0.2]
scale = "relative"

[parameter."command.latency_s"]
distribution = "uniform"
range = [0.0, 0.05]
scale = "absolute"

[parameter."thruster.limit_N"]
distribution = "uniform"
range = [-0.1, 0.1]
scale = "relative"

[parameter."command.jitter_s"]
distribution = "uniform"
range = [0.0, 0.03]
scale = "absolute"

[parameter."feedback.position_noise_m"]
distribution = "uniform"
range = [0.0, 0.003]
scale = "absolute"

[parameter."sensor.gyro_noise_deg_s"]
distribution = "normal"
sigma = 0.2
scale = "log10"

[parameter."sensor.pressure_bias_pa"]
distribution = "normal"
sigma = 20.0
scale = "absolute"
"""


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("u") / "small.toml"
    path.write_text(SMALL)
    return path


def test_shipped_uncertainty_file_loads():
    spec = load_uncertainty(SHIPPED)
    names = [p.name for p in spec.parameters]
    assert "metric.j2" in names and "drag.D4" in names and "thruster.efficiency" in names


def test_sampled_values_follow_the_file(small):
    """Sample i draws from SeedSequence(seed, spawn_key=(i,)), parameters in file order."""
    spec = load_uncertainty(small)
    lauv = Vehicle.load("lauv")
    nominal = nominal_flight(FlightOptions(), SensorErrors())
    truth = sample_truth(spec, lauv, 7, 3, nominal)
    rng = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(3,)))
    d1 = 7.569 * (1 + rng.normal(0, 0.1))
    j2 = 0.2213 * 10 ** rng.uniform(-1.0, 0.0)
    eff = 1 + rng.uniform(-0.2, 0.2, 6)
    latency = rng.uniform(0.0, 0.05)
    limit = 1 + rng.uniform(-0.1, 0.1, 6)
    jitter, noise = rng.uniform(0.0, 0.03), rng.uniform(0.0, 0.003)
    gyro_noise, pressure_bias = 0.3 * 10 ** rng.normal(0, 0.2), rng.normal(0, 20.0)
    assert truth.vehicle.drag[0] == d1 and truth.vehicle.metric[4, 4] == j2
    assert [t.efficiency for t in truth.vehicle.thrusters] == list(eff)
    assert truth.flight["command.latency_s"] == latency
    assert truth.vehicle.thrust_limits[1][4] == 1.5 * limit[4]  # the LAUV's 1.5 N thruster
    assert truth.vehicle.thrust_limits[0][0] == -1.2 * limit[0]
    assert (truth.flight["command.jitter_s"], truth.flight["feedback.position_noise_m"]) == (
        jitter, noise)
    settings = flight_settings(FlightOptions(feedback="onboard", control="lqr"),
                               {**truth.flight, "seed": 5.0})
    assert settings.sensors == SensorErrors(gyro_noise_deg_s=gyro_noise,
                                            pressure_bias_pa=pressure_bias)
    assert (settings.jitter_s, settings.noise, settings.seed) == (jitter, (noise, 0.0), 5)
    assert truth.values["thruster.efficiency[6]"] == eff[5]
    np.testing.assert_array_equal(truth.vehicle.thruster_matrix[:, 5],
                                  eff[5] * lauv.thruster_matrix[:, 5])


@pytest.mark.parametrize(("text", "message"), [
    ('[parameter."drag.D9"]\ndistribution = "normal"\nsigma = 1\nscale = "relative"\n',
     "field 'parameter.drag.D9'"),
    ('[parameter."drag.D1"]\ndistribution = "gamma"\nsigma = 1\nscale = "relative"\n',
     "'normal' or 'uniform'"),
    ('[parameter."drag.D1"]\ndistribution = "uniform"\nrange = [1, 0]\nscale = "absolute"\n',
     "low < high"),
    ('[parameter."metric.m1"]\ndistribution = "normal"\nsigma = 0.3\nscale = "relative"\n',
     "reaches zero"),
    ('[parameter."drag.D1"]\ndistribution = "normal"\nsigma = 1\nscale = "relative"\nx = 1\n',
     "unknown field 'parameter.drag.D1.x'"),
    ('[parameter."command.jitter_s"]\ndistribution = "normal"\nsigma = 1\nscale = "log10"\n',
     "expected 'absolute' (the nominal value is 0"),
])
def test_bad_uncertainty_file_is_one_line(tmp_path, capsys, text, message):
    path = tmp_path / "u.toml"
    path.write_text(text)
    code = main(["robust", "mission1", "--samples", "2", "--uncertainty", str(path),
                 "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and str(path) in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def _rows_csv(tmp_path: Path, job: Job, rows, name: str) -> str:
    columns = job.uncertainty.columns(6)
    write_samples(tmp_path / name, job, rows, columns)
    return (tmp_path / name).read_text()


def test_same_samples_on_one_process_two_processes_and_a_dask_cluster(small, tmp_path):
    job = Job("mission1", None, None, load_uncertainty(small), FlightOptions(control="lqr"), 11)
    one = _rows_csv(tmp_path, job, run(job, 6, chunk=2), "one.csv")
    two = _rows_csv(tmp_path, job, run(job, 6, workers=2, chunk=2), "two.csv")
    dask = _rows_csv(tmp_path, job, run(job, 6, workers=2, dask="local", chunk=2), "dask.csv")
    assert one == two == dask
    rows = list(csv.DictReader(one.splitlines()))
    assert [r["index"] for r in rows] == ["0", "1", "2", "3", "4", "5"]
    assert len({r["drag.D1"] for r in rows}) == 6  # six different truths
    assert len({r["final_position_m"] for r in rows}) == 6


def test_report_and_worst_vehicle_file_reproduce_the_sample(small, tmp_path):
    job = Job("mission1", None, None, load_uncertainty(small), FlightOptions(control="lqr"), 5)
    data = run_robust(job, 4, OutputFolder(tmp_path / "out"), paths=2, show_progress=False)
    out = tmp_path / "out"
    for name in ("samples.csv", "summary.json", "tube.png", "errors.png", "importance.png"):
        assert (out / name).stat().st_size > 100
    assert json.loads((out / "summary.json").read_text())["worst"] == data["worst"]
    worst = data["worst"]["index"]
    finals = [float(r["final_position_m"]) for r in csv.DictReader(open(out / "samples.csv"))]
    assert data["final_position_m"]["p50"] == pytest.approx(np.percentile(finals, 50))
    sampled = truth_of(job, worst)
    loaded = Vehicle.load(out / "worst_vehicle.toml")
    np.testing.assert_array_equal(loaded.metric, sampled.vehicle.metric)
    np.testing.assert_array_equal(loaded.thruster_matrix, sampled.vehicle.thruster_matrix)
    again = outcome(context(job), loaded, sampled.flight, job.options)
    assert again["final_position_m"] == data["worst"]["final_position_m"]
    line = next(x for x in (out / "worst_vehicle.toml").read_text().splitlines()
                if x.startswith("# Reproduce: geoauv "))
    words = line.removeprefix("# Reproduce: geoauv ").split()
    words[words.index("worst_vehicle.toml")] = str(out / "worst_vehicle.toml")
    words[words.index("DIR")] = str(tmp_path / "again")
    assert "--jitter" in words and "--seed" in words and "--noise" in words
    assert main([*words, "--no-figures"]) == 0
    flown = json.loads((tmp_path / "again" / "summary.json").read_text())
    assert flown["final_error"]["position_m"] == data["worst"]["final_position_m"]


def test_identified_sigmas_are_written_and_read_back(tmp_path):
    lauv = Vehicle.load("lauv")
    est = SimpleNamespace(sigma={"weight": 0.2, "buoyancy": 0.3,
                                 "center_of_gravity": np.array([0.001, 0.0, 0.002]),
                                 "center_of_buoyancy": np.array([0.0, 0.0, 0.004])},
                          metric_sigma=np.array([0.4, 0.4, 0.5, 0.001, 0.002, 0.001]))
    result = SimpleNamespace(vehicle=lauv, estimate=est, decay=None,
                             drag_sigma=np.array([0.5, 0.5, 0.6, np.nan, np.nan, np.nan]))
    path = tmp_path / "v.toml"
    path.write_text(SHIPPED.parent.parent.joinpath("src/geoauv/vehicles/lauv.toml").read_text()
                    + "\n" + dumps({"uncertainty": _uncertainty_tables(result)}))
    assert Vehicle.load(path).name == "lauv"  # the table does not disturb the vehicle
    params = {p.name: p for p in uncertainty_of_vehicle(path).parameters}
    assert "drag.D4" not in params and "center_of_gravity.y" not in params  # nan, 0: none
    assert params["center_of_gravity.z"].spread == (0.002,)
    assert params["center_of_gravity.z"].scale == "absolute"
    d1 = params["drag.D1"]  # log-normal with the same 1-sigma to first order
    assert d1.scale == "log10"
    assert d1.spread[0] * np.log(10.0) * 7.569 == pytest.approx(0.5, rel=1e-12)


def test_the_worst_sample_is_a_failure_first_then_the_largest_error():
    from geoauv.robust.montecarlo import Row
    from geoauv.robust.report import summary, worst_index
    from geoauv.robust.uncertainty import Uncertainty

    def row(i, final, ok):
        return Row(i, {"x": float(i)}, {"success": ok, "final_position_m": final,
                                        "final_attitude_deg": 1.0, "max_position_m": final,
                                        "max_attitude_deg": 1.0, "saturated_fraction": 0.1})
    rows = [row(0, 0.01, 1.0), row(1, 0.5, 0.0), row(2, 0.3, 0.0), row(3, 0.9, 1.0)]
    assert worst_index(rows) == 1 and worst_index(rows[2:]) == 2
    job = Job("mission1", None, None, Uncertainty(()), FlightOptions(), 0)
    data = summary(job, rows, ["x"], "w.toml", "mission1")
    assert data["success_rate"] == 0.5 and data["worst"]["index"] == 1
    assert data["final_position_m"]["p50"] == pytest.approx(0.4)  # of 0.01, 0.3, 0.5, 0.9
    assert data["saturated_fraction"]["mean"] == pytest.approx(0.1)


@pytest.mark.parametrize("law", [{}, {"imu": "imu3", "quantize": True, "predict": True,
                                     "latency_s": 0.03, "disturbance_gain": 0.4,
                                     "weights": Weights(0.005, 2, 0.05, 20, 0.3, 10)}],
                         ids=["defaults", "imu3-quantized-predicted-scales"])
def test_worst_onboard_sample_with_sensor_errors_is_reproduced(tmp_path, law):
    """Onboard feedback: the sensors' sampled errors go to the worst vehicle's [sensors]
    table, and the printed mission run line flies the sample again bit for bit, with every
    option the samples were flown with (the IMU, whole powers, the predictor, the LQR's
    scales, the observer's gain: a line that dropped one would fly another flight)."""
    from tests.test_truth_actuators import SHORT

    mission = tmp_path / "short.toml"
    mission.write_text(SHORT)
    spec = tmp_path / "sensors.toml"
    spec.write_text('[parameter."sensor.pressure_bias_pa"]\ndistribution = "normal"\n'
                    'sigma = 300.0\nscale = "absolute"\n\n[parameter."sensor.accel_bias_y"]\n'
                    'distribution = "normal"\nsigma = 5.0\nscale = "absolute"\n')
    job = Job(str(mission), None, None, load_uncertainty(spec),
              FlightOptions(control="lqr", feedback="onboard", **law), 3)
    data = run_robust(job, 2, OutputFolder(tmp_path / "out"), paths=0, show_progress=False)
    out = tmp_path / "out"
    worst = truth_of(job, data["worst"]["index"])
    table = (out / "worst_vehicle.toml").read_text()
    assert f"pressure_bias_pa = {worst.flight['sensor.pressure_bias_pa']!r}" in table
    line = next(x for x in table.splitlines() if x.startswith("# Reproduce: geoauv "))
    words = line.removeprefix("# Reproduce: geoauv ").split()
    words[words.index("worst_vehicle.toml")] = str(out / "worst_vehicle.toml")
    words[words.index("DIR")] = str(tmp_path / "again")
    assert main([*words, "--no-figures"]) == 0
    flown = json.loads((tmp_path / "again" / "summary.json").read_text())
    assert flown["final_error"]["position_m"] == data["worst"]["final_position_m"]
    assert flown["final_error"]["attitude_deg"] == data["worst"]["final_attitude_deg"]
    plain = tmp_path / "plain.toml"  # the same truth with the default sensors: flies otherwise
    plain.write_text(table[:table.index("\n[sensors]\n")])
    words[words.index(str(out / "worst_vehicle.toml"))] = str(plain)
    words[words.index(str(tmp_path / "again"))] = str(tmp_path / "plain")
    assert main([*words, "--no-figures"]) == 0
    other = json.loads((tmp_path / "plain" / "summary.json").read_text())
    assert other["final_error"]["position_m"] != flown["final_error"]["position_m"]


def test_a_worst_sample_below_its_mass_writes_no_unreadable_vehicle_file(tmp_path, capsys):
    """m2 drawn at 0.3..0.4 of lauv's 4.336 kg (1.30..1.73 kg) is below its mass 2.268 kg: a
    negative added mass, which the vehicle reader refuses. The robust run flies it (the
    dynamics take G and W as drawn) but writes no worst_vehicle.toml that geoauv would then
    refuse to read, and says why."""
    from tests.test_truth_actuators import SHORT

    mission = tmp_path / "short.toml"
    mission.write_text(SHORT)
    spec = tmp_path / "light.toml"
    spec.write_text('[parameter."metric.m2"]\ndistribution = "uniform"\nrange = [-0.7, -0.6]\n'
                    'scale = "relative"\n')
    out = tmp_path / "out"
    assert main(["robust", str(mission), "--samples", "2", "--uncertainty", str(spec),
                 "--paths", "0", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert not (out / "worst_vehicle.toml").exists()
    worst = json.loads((out / "summary.json").read_text())["worst"]
    assert worst["vehicle_file"] is None
    why = worst["vehicle_file_refused"]
    assert why.startswith("worst_vehicle.toml: field 'metric.translational_kg'")  # no staging
    assert "m1, m2, m3 >= mass_kg = 2.268 kg" in why
    m2 = json.loads(why.split(" = ", 1)[1].split(":")[0])[1]
    assert 0.3 * 4.336 <= m2 <= 0.4 * 4.336
    assert f"the worst sample is not a vehicle file geoauv reads ({why})" in printed
    index = worst["index"]  # and why: the draw itself, not the writer
    assert f"no worst_vehicle.toml: sample {index} has its sampled m2 = {m2:.4g} kg below its " \
           "mass 2.268 kg (a negative added mass" in printed
    assert worst["vehicle_file_why"].startswith(f"its sampled m2 = {m2:.4g} kg below")
    assert (out / "samples.csv").exists()  # the rest of the report is written


def test_shipped_uncertainty_samples_round_trip_through_the_vehicle_writer(tmp_path):
    """Truths drawn from the shipped LAUV uncertainty file, written by robust's vehicle
    writer (vehicle.vehicle_document, beside its reader) and read back: the same vehicle,
    array for array; a truth drawn with m_i below its mass (m2 = 4.336 kg of the LAUV against
    its 2.268 kg: log10 draws below log10(2.268 / 4.336) = -0.28, 1.4 sigma of 0.2, about 8 %
    of samples) is the one kind the reader refuses, and below_mass names it."""
    from geoauv.robust.report import below_mass, vehicle_toml, write_if_readable

    lauv = Vehicle.load("lauv")
    spec = load_uncertainty(SHIPPED)
    flight = nominal_flight(FlightOptions(), SensorErrors())
    written = refused = 0
    for index in range(40):
        truth = sample_truth(spec, lauv, 11, index, flight).vehicle
        path = tmp_path / f"v{index}.toml"
        why = write_if_readable(path, vehicle_toml(truth, f"sample {index}"))
        low = np.diag(truth.metric)[:3] < truth.mass * 0.99
        if low.any():
            refused += 1
            assert why is not None and "metric.translational_kg" in why
            assert not path.exists()
            assert f"m{int(np.argmax(low)) + 1} = " in below_mass(truth)
            continue
        written += 1
        assert why is None and below_mass(truth) == ""
        back = Vehicle.load(path)
        for name in ("metric", "drag", "linear_drag", "center_of_gravity",
                     "center_of_buoyancy", "thruster_matrix"):
            np.testing.assert_array_equal(getattr(back, name), getattr(truth, name), name)
        assert (back.weight, back.buoyancy, back.mass) == (truth.weight, truth.buoyancy,
                                                           truth.mass)
        np.testing.assert_array_equal(back.thrust_limits, truth.thrust_limits)
    assert written >= 30 and refused >= 1  # both kinds among the 40 draws


def test_samples_fly_the_mission_files_lqr_scales_unless_given(tmp_path):
    """A mission file's [control] table is the LQR's scales of every sample, as `mission run`
    flies it; --lqr-scales (FlightOptions.weights) replaces it; without either, the defaults."""
    from geoauv.robust.uncertainty import Uncertainty
    from tests.test_truth_actuators import SHORT

    mission = tmp_path / "short.toml"
    mission.write_text(SHORT + "\n[control]\nposition_m = 0.02\nattitude_deg = 3.0\n")
    ctx = context(Job(str(mission), None, None, Uncertainty(()), FlightOptions("lqr"), 0))
    flight = {**nominal_flight(FlightOptions(), SensorErrors()), "seed": 0.0}
    assert ctx.settings(FlightOptions("lqr"), flight).weights == Weights(
        position_m=0.02, attitude_deg=3.0)
    given = Weights(0.005, 2, 0.05, 20, 0.3, 10)
    assert ctx.settings(FlightOptions("lqr", weights=given)).weights == given
    assert flight_settings(FlightOptions("lqr")).weights == Weights()


@pytest.mark.parametrize("control,feedback", [("open", "truth"), ("lqr", "truth"),
                                              ("lqr", "onboard"), ("pd", "onboard")])
def test_the_columns_said_unread_change_no_flight_and_the_others_do(tmp_path, control,
                                                                     feedback):
    """Each sampled flight or sensor column moved off its nominal value, one at a time, on
    the short mission: the flight's final error stays bit for bit where
    robust.flights.unread says the flight never reads the column, and moves where it says it
    does; the summary ranks only the columns read (a correlation of an unread one would rank
    noise: the truth feedback once ranked an accelerometer bias eighth, 0.35) and lists the
    rest."""
    from geoauv.robust.flights import unread
    from geoauv.robust.report import summary
    from tests.test_truth_actuators import SHORT

    mission = tmp_path / "short.toml"
    mission.write_text(SHORT)
    options = FlightOptions(control=control, feedback=feedback, jitter_s=0.01)
    job = Job(str(mission), None, None, load_uncertainty(SHIPPED), options, 3)
    ctx = context(job)
    nominal = {**nominal_flight(options, SensorErrors()), "seed": 3.0}
    lauv = Vehicle.load("lauv")
    base = outcome(ctx, lauv, nominal, options)["final_position_m"]
    moved = {"command.latency_s": 0.04, "command.jitter_s": 0.03,
             "feedback.position_noise_m": 0.01, "feedback.attitude_noise_deg": 0.5,
             "sensor.gyro_bias_deg_s": 2.0, "sensor.gyro_noise_deg_s": 3.0,
             "sensor.accel_noise_counts": 4.0, "sensor.accel_bias_x": 6.0,
             "sensor.accel_bias_y": -6.0, "sensor.accel_bias_z": 6.0,
             "sensor.pressure_noise_pa": 300.0, "sensor.pressure_bias_pa": 500.0}
    assert set(moved) == set(nominal) - {"seed"}  # every flight and sensor column
    for column, value in moved.items():
        flown = outcome(ctx, lauv, {**nominal, column: value}, options)["final_position_m"]
        assert (flown == base) == unread(options, column), column
    rows = [SimpleNamespace(index=i, values={"drag.D1": i, **nominal},
                            outcome={"success": 1.0, "final_position_m": 0.1 * i,
                                     "final_attitude_deg": 0.0, "max_position_m": 0.0,
                                     "max_attitude_deg": 0.0, "saturated_fraction": 0.0})
            for i in range(4)]
    data = summary(job, rows, ["drag.D1", *moved], "w.toml", "short")
    read = [c for c in moved if not unread(options, c)]
    assert set(data["importance_spearman_final_position"]) == {"drag.D1", *read}
    assert data["unread_by_the_flight"] == [c for c in moved if c not in read]
