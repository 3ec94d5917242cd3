"""The one TOML writer (geoauv.tomlwrite): every file geoauv writes reads back as what it wrote."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from geoauv import Vehicle
from geoauv.mission import load_mission, parse_mission
from geoauv.planner import RouteSettings, plan_route
from geoauv.robust.report import vehicle_toml as robust_vehicle_toml
from geoauv.tomlwrite import Commented, Table, dumps, value_text
from geoauv.vehicle import available_vehicles, vehicle_document


def test_numpy_scalars_are_written_as_plain_numbers():
    # numpy 2 prints np.float64(0.1) for repr(np.float64(0.1)): the bug of `plan --profile`
    assert value_text(np.float64(0.1)) == "0.1"
    assert value_text(np.int64(3)) == "3"
    assert value_text(np.bool_(True)) == "true"
    assert value_text(np.array([[1.0, 2.5], [0.0, -3.0]])) == "[[1.0, 2.5], [0.0, -3.0]]"
    assert value_text(1 / 3) == repr(1 / 3)  # full precision


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), np.float64("-inf")])
def test_non_finite_numbers_are_refused(bad):
    with pytest.raises(ValueError, match="non-finite"):
        value_text(bad)


def test_document_round_trip_with_comments_quoting_and_tables():
    doc = {"a": Commented(np.float64(2.5), "m"), "say": 'he said "hi" \\ there',
           "t": Table({"x": [1, 2]}, comment="first line\nsecond line"),
           "u": {"metric.m1": {"sigma": 0.1}},  # a quoted key, a table of tables only
           "row": [{"k": 1}, {"k": 2}]}
    text = dumps(doc, header="a header")
    assert text.startswith("# a header\n")
    assert "a = 2.5  # m" in text and "# first line\n# second line\n[t]" in text
    assert "[u]" not in text and '[u."metric.m1"]' in text
    assert tomllib.loads(text) == {"a": 2.5, "say": 'he said "hi" \\ there', "t": {"x": [1, 2]},
                                   "u": {"metric.m1": {"sigma": 0.1}},
                                   "row": [{"k": 1}, {"k": 2}]}


def _same_vehicle(a: Vehicle, b: Vehicle) -> bool:
    """Every field equal, exactly (arrays element by element; the path is not compared)."""
    from dataclasses import fields

    return all(np.array_equal(getattr(a, f.name), getattr(b, f.name))
               if isinstance(getattr(a, f.name), np.ndarray) else
               getattr(a, f.name) == getattr(b, f.name)
               for f in fields(Vehicle) if f.name != "path")


@pytest.mark.parametrize("name", available_vehicles())
def test_shipped_vehicles_read_back_equal(tmp_path, name):
    vehicle = Vehicle.load(name)
    path = tmp_path / "v.toml"
    path.write_text(dumps(vehicle_document(vehicle)))
    assert _same_vehicle(Vehicle.load(path), vehicle)


def test_robust_worst_vehicle_with_sensors_reads_back(tmp_path):
    from geoauv.sensing.onboard import SensorErrors, sensor_errors

    vehicle = Vehicle.load("lauv-as-built")
    sensors = SensorErrors()
    path = tmp_path / "worst.toml"
    path.write_text(robust_vehicle_toml(vehicle, "the worst sample\nof a run", sensors))
    assert path.read_text().startswith("# the worst sample\n# of a run\n")
    assert _same_vehicle(Vehicle.load(path), vehicle)
    assert sensor_errors(path) == sensors


@pytest.mark.parametrize("profile", ["time-optimal", "quintic", "cubic"])
def test_plans_of_every_profile_read_back(tmp_path, profile):
    vehicle = Vehicle.load("lauv")
    routed = plan_route(vehicle, ((0, 0, 1), np.zeros(3)),
                        ((1.0, 0.5, 1.2), np.radians([0, 0, 30])), RouteSettings(profile=profile))
    text = routed.mission.to_toml()
    assert "np." not in text
    again = parse_mission(tomllib.loads(text), "plan.toml")
    assert len(again.segments) == len(routed.mission.segments)
    for a, b in zip(again.segments, routed.mission.segments, strict=True):
        assert a.duration == b.duration and np.array_equal(a.twist, b.twist)
        assert a.name == b.name
    # the same plan: the same poses at the end
    assert np.array_equal(again.plan().motions[-1].end, routed.mission.plan().motions[-1].end)


@pytest.mark.parametrize("name", ["mission1", "mission2", "mission3"])
def test_missions_read_back_equal(name):
    mission = load_mission(name)
    text = mission.to_toml()
    again = parse_mission(tomllib.loads(text), mission.path)
    assert again.to_toml() == text  # a fixed point: nothing lost or changed in the round trip
    assert len(again.obstacles.items) == len(mission.obstacles.items)


def test_the_pad_profile_file_reads_back(tmp_path):
    """The station's mapping screen saves the pad profile through tomlwrite."""
    from geoauv.station.proportional import AxisMap, load_profile, profile_toml

    profile = {"surge": AxisMap("triggers", 0, 1, 0.05), "heave": AxisMap("axis", 1, -1, 0.15),
               "roll": AxisMap("axis", 2, 1, 0.0), "pitch": AxisMap("axis", 3, -1, 0.9),
               "yaw": AxisMap("axis", 7, 1, 1 / 3)}
    text = profile_toml(profile)
    path = tmp_path / "pad.toml"
    path.write_text(text)
    assert load_profile(path) == profile
    assert text.startswith("# geoauv station pad profile: wrench axis <- pad axis")
    assert tomllib.loads(text)["yaw"] == {"source": "axis", "index": 7, "sign": 1,
                                          "dead_zone": 1 / 3}  # full precision


def test_the_synthetic_tow_file_reads_back(tmp_path):
    """identify synthesize's drag-tow file through tomlwrite: read by the tow reader as the
    experiment it describes (lb and kgf converted by the reader: 1 lb = 0.45359237 kg,
    1 kgf = 9.80665 N)."""
    from geoauv.identify.synthetic import LABEL, tow_file
    from geoauv.identify.tow import load_tow

    vehicle = Vehicle.load("lauv")
    text = tow_file(vehicle, np.random.default_rng(3))
    path = tmp_path / "tow.toml"
    path.write_text(text)
    tow = load_tow(path)
    assert text.startswith(f"# {LABEL}.\n") and tow.synthetic and tow.description == LABEL
    assert (tow.height, tow.model, tow.friction) == (0.94, "accelerating", 0.0)
    length, beam, height = vehicle.dimensions
    assert [a.axis for a in tow.axes] == ["surge", "sway", "heave"]
    assert [a.area for a in tow.axes] == pytest.approx([beam * height, length * height,
                                                        length * beam], rel=1e-5)
    raw = tomllib.loads(text)["axis"]
    for axis in tow.axes:
        assert [t.weight for t in axis.trials] == pytest.approx([0.45359237] * 4
                                                                + [3 * 0.45359237] * 4)
        written = raw[axis.axis]["trial"]
        for trial, row in zip(axis.trials, written, strict=True):
            assert trial.fall_time == row["fall_time_s"] == round(row["fall_time_s"], 2)
            assert trial.tension == pytest.approx(np.array(row["tension"]) * 9.80665)


def test_the_synthetic_decay_file_reads_back(tmp_path):
    """identify synthesize's decay file through tomlwrite: its records (the shipped seed-1
    CSVs) are read with the release angles of the synthesis, 30 and 25 deg, none for yaw."""
    import shutil

    from geoauv.identify.decay import load_decay
    from geoauv.identify.synthetic import decay_file

    examples = Path(__file__).resolve().parents[1] / "examples" / "identify"
    names = {axis: f"decay-{axis}.csv" for axis in ("roll", "pitch", "yaw")}
    for name in [*names.values(), "lauv-truth.toml"]:
        shutil.copy(examples / name, tmp_path / name)
    text = decay_file(names)
    (tmp_path / "decay.toml").write_text(text)
    decay = load_decay(tmp_path / "decay.toml")
    assert decay.synthetic and decay.neutral_ballast and not decay.fit_buoyancy_offset
    assert [(r.axis, r.release_angle) for r in decay.records] == [
        (0, pytest.approx(np.radians(30.0))), (1, pytest.approx(np.radians(25.0))), (2, 0.0)]
    assert "release_angle_deg" not in tomllib.loads(text)["record"][2]
