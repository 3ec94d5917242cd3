"""The one TOML writer (geoauv.tomlwrite): every file geoauv writes reads back as what it wrote."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from geoauv import Vehicle
from geoauv.mission import load_mission, parse_mission
from geoauv.planner import plan_route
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
    from geoauv.control.sensors import SensorErrors, sensor_errors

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
                        ((1.0, 0.5, 1.2), np.radians([0, 0, 30])), profile=profile)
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
