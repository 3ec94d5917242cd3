"""Vehicle files: the shipped LAUV reproduces the thesis, and every mistake is one clear line."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from geoauv import Vehicle
from geoauv.errors import VehicleFileError
from geoauv.vehicle import resolve_vehicle_path

# Thruster matrix T printed in thesis section 4.2 (transcribed from the text).
THESIS_T = np.array([
    [0, 0, 0, 0, -1, -1],
    [0, 0, 0, 0, 0, 0],
    [-1, -1, -1, -1, 0, 0],
    [-0.0805, -0.0805, 0.0805, 0.0805, 0, 0],
    [0.0795, -0.0795, -0.0795, 0.0795, -0.08, -0.08],
    [0, 0, 0, 0, 0.095, -0.095],
])


def test_lauv_geometry_reproduces_thesis_thruster_matrix(lauv):
    assert np.allclose(lauv.thruster_matrix, THESIS_T, rtol=0, atol=1e-15)
    assert np.linalg.matrix_rank(lauv.thruster_matrix) == 5


def test_lauv_table4(lauv):
    assert np.allclose(np.diag(lauv.metric), [4.0021, 4.3360, 7.4976, 0.0153, 0.2213, 0.0178])
    assert np.allclose(lauv.drag, [7.569, 7.717, 11.764, 4, 4, 8])
    assert lauv.net_buoyancy == pytest.approx(24.987 - 22.241)
    assert lauv.is_diagonal
    assert all(t.motor.estimate for t in lauv.thrusters)


LAUV_TEXT = resolve_vehicle_path("lauv").read_text()


def write_variant(tmp_path: Path, old: str, new: str) -> Path:
    assert old in LAUV_TEXT, old
    path = tmp_path / "variant.toml"
    path.write_text(LAUV_TEXT.replace(old, new, 1))
    return path


MISTAKES = [
    ("mass_kg = 2.268\n", "", r"missing field 'mass\.mass_kg'"),
    ("mass_kg = 2.268", "mass_kg = -2.268", r"'mass\.mass_kg' = -2\.268: expected a positive"),
    ("rotational_kg_m2 = [0.0153, 0.2213, 0.0178]", "rotational_kg_m2 = [0.0153, 0, 0.0178]",
     r"'metric\.rotational_kg_m2'.*expected 3 positive numbers"),
    ("translational_kg_per_m = [7.569, 7.717, 11.764]",
     "translational_kg_per_m = [7.569, -7.717, 11.764]",
     r"'drag\.translational_kg_per_m'.*expected 3 numbers in \[0, "),
    ("direction = [0.0, 0.0, -1.0]", "direction = [0.0, 0.0, 0.0]",
     r"'thruster\[1\]\.direction'.*non-zero direction"),
    ("buoyancy_N = 24.987", "buoyancy_N = 24.987\nbuoyancy_kg = 3",
     r"unknown field 'mass\.buoyancy_kg'"),
    ("buoyancy_N = 24.987", 'buoyancy_N = "24.987 N"',
     r"'mass\.buoyancy_N' = '24\.987 N': expected a number \(N\)"),
    ("position_m = [0.0795, 0.0805, 0.0]", "position_m = [0.0795, 0.0805]",
     r"'thruster\[1\]\.position_m'.*expected a list of 3 numbers \(m\)"),
    ('motor = "rcx"', 'motor = "rcx2"', r"'thruster\[1\]\.motor' = 'rcx2'"),
    ("weight_N = 22.241", "weight_N = 30.0", r"'mass\.weight_N' = 30\.0: expected mass_kg \* g"),
    ("[drag]", "[drag\n", r"not valid TOML"),
    ('port = "mux:1"', 'port = "mux:1"\nefficiency = 0', r"'thruster\[1\]\.efficiency' = 0"),
    ('port = "mux:1"', 'port = "mux:1"\nefficiency = 2.5',
     r"efficiency' = 2\.5: expected a positive number <= 2"),
    ('port = "mux:1"', 'port = "mux:1"\nefficiency = nan', r"efficiency' = nan"),
    ('port = "mux:1"', 'port = "mux:1"\nefficiency = "high"', r"efficiency' = 'high'"),
]


@pytest.mark.parametrize(("old", "new", "message"), MISTAKES)
def test_mistakes_raise_one_clear_error(tmp_path, old, new, message):
    path = write_variant(tmp_path, old, new)
    with pytest.raises(VehicleFileError, match=message) as info:
        Vehicle.load(path)
    text = str(info.value)
    assert "\n" not in text and str(path) in text


def test_mistake_on_the_command_line_is_one_line_and_exit_2(tmp_path):
    path = write_variant(tmp_path, "mass_kg = 2.268", "mass_kg = 0")
    proc = subprocess.run([sys.executable, "-m", "geoauv", "vehicle", "show", str(path)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "mass.mass_kg" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_unknown_vehicle_name_lists_the_shipped_ones():
    with pytest.raises(VehicleFileError, match="unknown vehicle 'nope'.*lauv"):
        Vehicle.load("nope")


FULL = """[metric]
matrix = [
  [4.0, 0, 0, 0, 0.1, 0],
  [0, 4.3, 0, -0.1, 0, 0],
  [0, 0, 7.5, 0, 0, 0],
  [0, -0.1, 0, 0.02, 0, 0],
  [0.1, 0, 0, 0, 0.22, 0],
  [0, 0, 0, 0, 0, 0.018],
]
"""
DIAGONAL = """[metric]
# Rigid body plus added mass (slender-body theory): m_i = m + M_f^i, j_i = I_b^i + J_f^i.
translational_kg = [4.0021, 4.3360, 7.4976]
rotational_kg_m2 = [0.0153, 0.2213, 0.0178]
"""


def test_full_mass_matrix_is_accepted(tmp_path):
    vehicle = Vehicle.load(write_variant(tmp_path, DIAGONAL, FULL))
    assert vehicle.metric[0, 4] == 0.1 and not vehicle.is_diagonal


@pytest.mark.parametrize(("change", "message"), [
    (("[0, 0, 0, 0, 0, 0.018]", "[0, 0, 0, 0, 0, -0.018]"), "positive-definite"),
    (("[0.1, 0, 0, 0, 0.22, 0]", "[0.2, 0, 0, 0, 0.22, 0]"), "symmetric"),
])
def test_full_mass_matrix_is_checked(tmp_path, change, message):
    path = write_variant(tmp_path, DIAGONAL, FULL.replace(*change))
    with pytest.raises(VehicleFileError, match=re.escape(message)):
        Vehicle.load(path)


def test_efficiency_scales_the_thruster_column(tmp_path, lauv):
    weak = Vehicle.load(write_variant(tmp_path, 'port = "B"', 'port = "B"\nefficiency = 0.95'))
    assert [t.efficiency for t in weak.thrusters] == [1.0] * 4 + [0.95, 1.0]
    assert np.allclose(weak.thruster_matrix[:, 4], 0.95 * lauv.thruster_matrix[:, 4])
    assert np.array_equal(weak.thruster_matrix[:, :4], lauv.thruster_matrix[:, :4])


def test_a_mass_above_the_metric_is_refused_in_one_line(tmp_path):
    # m2 = 4.336 kg in lauv.toml: a body of 5 kg cannot have it (added mass >= 0)
    path = write_variant(tmp_path, "mass_kg = 2.268\nweight_N = 22.241",
                         "mass_kg = 5.0\nweight_N = 49.03325")
    with pytest.raises(VehicleFileError, match=r"'metric\.translational_kg' = \[4\.0021, "
                       r"4\.336, 7\.4976\]: expected m1, m2, m3 >= mass_kg = 5 kg") as info:
        Vehicle.load(path)
    assert "\n" not in str(info.value)


def test_the_metric_derived_from_mass_and_added_mass(tmp_path):
    """added_mass_kg: m_i = mass_kg + added_i, j_i = rigid + added inertia (Table 4's sums),
    so that a changed mass_kg changes the metric with it."""
    derived = ("added_mass_kg = [1.7341, 2.068, 5.2296]\nrigid_inertia_kg_m2 = [0.01, 0.02, "
               "0.012]\nadded_inertia_kg_m2 = [0.0053, 0.2013, 0.0058]")
    text = Path(resolve_vehicle_path("lauv")).read_text()
    text = re.sub(r"translational_kg = .*\nrotational_kg_m2 = .*\n", derived + "\n", text)
    (tmp_path / "a.toml").write_text(text)
    a = Vehicle.load(tmp_path / "a.toml")
    # 2.268 + 1.7341 = 4.0021 etc.: the thesis's Table 4 entries, by hand
    assert np.allclose(np.diag(a.metric), [4.0021, 4.3360, 7.4976, 0.0153, 0.2213, 0.0178],
                       rtol=0, atol=1e-12)
    heavier = text.replace("mass_kg = 2.268\nweight_N = 22.241", "mass_kg = 3.0\nweight_N = 29.42")
    (tmp_path / "b.toml").write_text(heavier)
    b = Vehicle.load(tmp_path / "b.toml")
    assert np.allclose(np.diag(b.metric)[:3], [4.7341, 5.068, 8.2296], rtol=0, atol=1e-12)
    both = text.replace(derived, derived + "\ntranslational_kg = [4.0, 4.3, 7.5]")
    (tmp_path / "c.toml").write_text(both)
    with pytest.raises(VehicleFileError, match="no given metric beside added_mass_kg"):
        Vehicle.load(tmp_path / "c.toml")


def test_show_json_is_standard_json_and_no_thrust_means_no_speed(lauv):
    """No thruster pushes the LAUV sideways (THESIS_T's sway row is zero), so its sway
    envelope is 0 .. 0 N and the steady speed under it is 0 m/s (D v^2 = 0), not 0/0 = NaN;
    ``--json`` must parse with a strict reader (no NaN or Infinity tokens)."""
    import json

    assert lauv.terminal_speed(1, 0.0) == 0.0
    proc = subprocess.run([sys.executable, "-W", "error", "-m", "geoauv", "vehicle", "show",
                           "lauv", "--json"], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == ""

    def refuse(token):
        raise ValueError(f"non-standard JSON token {token}")

    info = json.loads(proc.stdout, parse_constant=refuse)
    assert info["terminal_speed"]["sway"] == {"at_max": 0.0, "at_min": 0.0, "unit": "m/s"}


def test_standard_json_writes_null_for_non_finite_numbers(tmp_path):
    """An undamped axis has an infinite terminal speed: standard JSON has no such number."""
    import json

    from geoauv.jsontext import dumps, write_json

    data = {"v": float("inf"), "rows": [1.5, float("nan"), (2, -float("inf"))], "n": 3}
    assert json.loads(dumps(data)) == {"v": None, "rows": [1.5, None, [2, None]], "n": 3}
    write_json(tmp_path / "s.json", data)
    assert (tmp_path / "s.json").read_text().endswith("}\n")
    assert json.loads((tmp_path / "s.json").read_text())["v"] is None
