"""Property-based: bad vehicle files, mission files, CSV tables and CLI numbers are each one
line on stderr and exit code 2 — no traceback, nothing written, no hang.

The CLI runs in-process (``geoauv.cli.main``) inside a fresh working folder per example; the
folder's contents before and after must be the same apart from the input files themselves.
"""

import contextlib
import io
import json
import math
import os
import tempfile
import time
import tomllib
from importlib import resources
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from geoauv.cli import main
from tests.tomlgen import numeric_leaves, replaced, write_toml

SETTINGS = settings(max_examples=25, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])
LAUV = tomllib.loads((resources.files("geoauv") / "vehicles" / "lauv.toml").read_text())
MISSION1 = tomllib.loads((resources.files("geoauv") / "missions" / "mission1.toml").read_text())
# Numbers no field accepts: not finite, or far beyond every range (the largest is 1e8).
BAD_NUMBERS = st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 1e12, -1e12])
HANG_GUARD_S = 60  # a guard against a hang, not a speed claim


# -- running the CLI in-process, in a fresh folder ------------------------------------------

def snapshot(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def run_bad(argv_of, files: dict[str, str | dict]) -> str:
    """Run ``geoauv`` on files written into a fresh folder; assert the bad-input contract."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name, content in files.items():
            if isinstance(content, dict):
                write_toml(folder / name, content)
            else:
                (folder / name).write_text(content)
        before = snapshot(folder)
        err, out = io.StringIO(), io.StringIO()
        cwd = os.getcwd()
        clock = time.perf_counter()
        try:
            os.chdir(folder)
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
                code = main(argv_of(folder))
        finally:
            os.chdir(cwd)
        elapsed = time.perf_counter() - clock
        text = err.getvalue()
        assert code == 2, (code, text, out.getvalue())
        assert text.count("\n") == 1 and text.endswith("\n"), text
        assert "Traceback" not in text
        assert snapshot(folder) == before, "something was written"
        assert elapsed < HANG_GUARD_S
        return text


VEHICLE_LEAVES = [p for p in numeric_leaves(LAUV) if p[0] != "vehicle"]
MISSION_LEAVES = list(numeric_leaves(MISSION1))


@SETTINGS
@given(path=st.sampled_from(VEHICLE_LEAVES), bad=BAD_NUMBERS)
def test_a_bad_number_anywhere_in_a_vehicle_file_is_one_line(path, bad):
    vehicle = replaced(LAUV, path, bad)
    text = run_bad(lambda d: ["simulate", "--vehicle", str(d / "v.toml"), "--thrust",
                              "0,0,0,0,0,0", "--duration", "1", "--out", str(d / "out")],
                   {"v.toml": vehicle})
    assert "v.toml" in text and _key(path) in text and _written(bad) in text


def _key(path: tuple) -> str:
    """The name of the field a path into a TOML document ends in."""
    return next(k for k in reversed(path) if isinstance(k, str))


def _written(value: float) -> str:
    """How a message writes a bad number of a file: as Python writes it."""
    return repr(value)


def _same_direction(v):
    for t in v["thruster"]:
        t["direction"], t["position_m"] = [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]


def _duplicate_name(v):
    v["thruster"][1]["name"] = v["thruster"][0]["name"]


def _empty_name(v):
    v["vehicle"]["name"] = "  "


def _curve_power(v):
    v["motor"]["xl"]["thrust_curve_power"][-1] = 1000


def _max_thrust(v):
    v["motor"]["rcx"]["max_thrust_N"] = 5.0


def _not_a_table(v):
    v["mass"] = 3


STRUCTURAL = [(_same_direction, "independent directions"), (_duplicate_name, "not used before"),
              (_empty_name, "non-empty name"), (_curve_power, "thrust_curve_power"),
              (_max_thrust, "max_thrust_N"), (_not_a_table, "a table")]


@SETTINGS
@given(case=st.sampled_from(STRUCTURAL),
       command=st.sampled_from(["show", "simulate", "dvf"]))
def test_inconsistent_vehicle_files_are_one_line(case, command):
    change, message = case
    vehicle = json.loads(json.dumps(LAUV))
    change(vehicle)
    argv = {"show": lambda d: ["vehicle", "show", str(d / "v.toml")],
            "simulate": lambda d: ["simulate", "--vehicle", str(d / "v.toml"), "--thrust",
                                   "0,0,0,0,0,0", "--duration", "1", "--out", str(d / "o")],
            "dvf": lambda d: ["dvf", "--vehicle", str(d / "v.toml"), "--thrusters"]}[command]
    assert message in run_bad(argv, {"v.toml": vehicle})


@SETTINGS
@given(data=st.binary(min_size=1, max_size=200).filter(lambda b: not _is_utf8(b)))
def test_a_vehicle_file_that_is_not_text_is_one_line(data):
    with tempfile.TemporaryDirectory() as tmp:
        Path(tmp, "bin.toml").write_bytes(data)
        path = Path(tmp, "bin.toml")
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            assert main(["vehicle", "show", str(path)]) == 2
        assert "not UTF-8" in err.getvalue() and err.getvalue().count("\n") == 1


def _is_utf8(data: bytes) -> bool:
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return True


@SETTINGS
@given(path=st.sampled_from(MISSION_LEAVES), bad=BAD_NUMBERS,
       action=st.sampled_from(["check", "run"]))
def test_a_bad_number_anywhere_in_a_mission_file_is_one_line(path, bad, action):
    mission = replaced(MISSION1, path, bad)
    extra = ["--out", "out"] if action == "run" else []
    text = run_bad(lambda d: ["mission", action, str(d / "m.toml"), *extra],
                   {"m.toml": mission})
    assert "m.toml" in text and _key(path) in text and _written(bad) in text


BAD_FORMULAS = st.sampled_from([
    "__import__('os').system('touch PWNED') * 0 + 3*u**2 - 2*u**3", "0*9**9**9",
    "sqrt(u - 2)", "open('x', 'w')", "u" * 600, "3*u**2 - 2*u**3 + 1j", "log(u)",
])


@SETTINGS
@given(formula=BAD_FORMULAS, action=st.sampled_from(["check", "run"]))
def test_a_bad_formula_in_a_mission_is_one_line_and_runs_nothing(formula, action):
    mission = json.loads(json.dumps(MISSION1))
    mission["segment"][0]["reparameterization"] = formula
    extra = ["--out", "out"] if action == "run" else []
    text = run_bad(lambda d: ["mission", action, str(d / "m.toml"), *extra],
                   {"m.toml": mission})
    assert "reparameterization" in text  # and run_bad checked that no PWNED file appeared


@SETTINGS
@given(z=st.floats(-1e4, -1e-3))
def test_a_mission_starting_above_the_surface_is_refused(z):
    mission = replaced(MISSION1, ("start", "position_m", 2), z)
    assert "below the surface" in run_bad(lambda d: ["mission", "check", str(d / "m.toml")],
                                          {"m.toml": mission})


GOOD_ROW = [0.0, -0.5, -0.5, -0.5, -0.5, 0.0, 0.0]
BAD_CELLS = st.sampled_from(["nan", "inf", "-inf", "1e300", "x", "", "0x10", "1,2"])


@SETTINGS
@given(rows=st.integers(2, 6), bad_row=st.integers(0, 5), column=st.integers(0, 6),
       cell=BAD_CELLS, blanks=st.integers(0, 3))
def test_a_bad_cell_in_a_thrust_table_names_its_file_line(rows, bad_row, column, cell,
                                                           blanks):
    bad_row = min(bad_row, rows - 1)
    lines = ["t,u_1,u_2,u_3,u_4,u_5,u_6"] + [""] * blanks
    for k in range(rows):
        row = [str(float(k))] + [str(v) for v in GOOD_ROW[1:]]
        if k == bad_row:
            row[column] = cell
        lines.append(",".join(row))
    file_line = 1 + blanks + bad_row + 1
    text = run_bad(lambda d: ["simulate", "--thrust-table", "u.csv", "--duration", "2",
                              "--start", "0,0,3,0,0,0", "--out", "out"],
                   {"u.csv": "\n".join(lines) + "\n"})
    assert f"u.csv: line {file_line}:" in text
    if "," not in cell:  # (a cell "1,2" makes the row one number too long instead)
        assert f"{'t' if column == 0 else f'u_{column}'} = " in text  # the column


@SETTINGS
@given(before=st.lists(st.sampled_from(["", "# a comment", "#"]), max_size=4),
       rows=st.lists(st.sampled_from(["", "# note", "ROW"]), min_size=3, max_size=12),
       column=st.integers(0, 1), cell=st.sampled_from(["nan", "inf", "x", "", "-inf"]))
def test_a_bad_cell_in_a_gyro_record_names_its_file_line(before, rows, column, cell):
    """Comment and blank lines are counted: the line is the file's, as an editor shows it."""
    lines = [*before, "time_s,rate_deg_s"]
    data = [k for k, r in enumerate(rows) if r == "ROW"]
    assume(data)
    bad, t = data[len(data) // 2], 0
    for k, r in enumerate(rows):
        if r != "ROW":
            lines.append(r)
            continue
        cells = [f"{0.01 * t:.2f}", "1.5"]
        t += 1
        if k == bad:
            cells[column] = cell
            file_line = len(lines) + 1
        lines.append(",".join(cells))
    decay = ('[experiment]\nvehicle = "lauv"\n[[record]]\naxis = "yaw"\n'
             'data = "g.csv"\n')
    text = run_bad(lambda d: ["identify", "decay", str(d / "d.toml")],
                   {"d.toml": decay, "g.csv": "\n".join(lines) + "\n"})
    name = ("time_s", "rate_deg_s")[column]
    assert f"g.csv: line {file_line}: {name} = {cell!r}" in text


NUMBER_OPTIONS = [
    (["simulate", "--thrust", "0,0,0,0,0,0", "--out", "o"], "--duration", "1"),
    (["simulate", "--thrust", "0,0,0,0,0,0", "--duration", "1", "--out", "o"], "--rtol", None),
    (["simulate", "--thrust", "0,0,0,0,0,0", "--duration", "1", "--out", "o"],
     "--sample-rate", None),
    (["mission", "run", "mission1", "--out", "o"], "--rtol", None),
    (["mission", "run", "mission1", "--out", "o"], "--sample-rate", None),
    (["plan", "--from", "0,0,1,0,0,0", "--to", "1,0,1,0,0,0", "--out", "o"], "--rtol", None),
    (["plan", "--from", "0,0,1,0,0,0", "--to", "1,0,1,0,0,0", "--out", "o"],
     "--segment-duration", None),
    (["plan", "--from", "0,0,1,0,0,0", "--to", "1,0,1,0,0,0", "--objective", "energy",
      "--out", "o"], "--total-time", None),
    (["identify", "synthesize", "--out", "o"], "--seed", None),
    (["dvf", "check", "--xi", "1,0,0,0,0,0"], "--tol", None),
]
BAD_OPTION_VALUES = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "1e300", "-1e300", "1e9", "-1", "0", "x", "1e",
                     "--", "0x1p3", "1_000_000_000"]),
    st.floats(allow_nan=False).filter(lambda v: abs(v) > 1e6).map(repr),
)


@SETTINGS
@given(option=st.sampled_from(NUMBER_OPTIONS), value=BAD_OPTION_VALUES)
def test_bad_numbers_on_the_command_line_are_one_line(option, value):
    base, name, _ = option
    assume(not (name == "--seed" and _valid_seed(value)))  # e.g. 0 and 1e9 are good seeds
    text = run_bad(lambda d: [*base, f"{name}={value}"], {})
    assert name in text and f"'{value}'" in text


@pytest.mark.parametrize("option", NUMBER_OPTIONS, ids=lambda o: f"{o[0][0]} {o[1]}")
def test_a_double_dash_value_is_one_line(option):
    """``--rtol=--``: Python 3.11's argparse dropped the "--" and handed the option [] unchecked
    (a traceback in dvf check and plan, a silently accepted tolerance elsewhere); found by the
    test above, whose draws reach "--" only sometimes."""
    base, name, _ = option
    text = run_bad(lambda d: [*base, f"{name}=--"], {})
    assert name in text and "'--'" in text


def _valid_seed(text: str) -> bool:
    try:
        value = float(text)
    except ValueError:
        return False
    return value.is_integer() and 0 <= value < 2**32


VECTOR_OPTIONS = [
    (["simulate", "--duration", "1", "--out", "o"], "--thrust", 6),
    (["simulate", "--thrust", "0,0,0,0,0,0", "--duration", "1", "--out", "o"], "--start", 6),
    (["simulate", "--thrust", "0,0,0,0,0,0", "--duration", "1", "--out", "o"], "--velocity", 6),
    (["plan", "--to", "1,0,1,0,0,0", "--out", "o"], "--from", 6),
    (["plan", "--from", "0,0,1,0,0,0", "--out", "o"], "--to", 6),
    (["dvf", "check"], "--xi", 6),
]


@SETTINGS
@given(option=st.sampled_from(VECTOR_OPTIONS), position=st.integers(0, 5),
       bad=st.sampled_from(["nan", "inf", "-1e300", "1e300", "x", ""]),
       negative=st.booleans())
def test_bad_vectors_are_one_line_even_when_typed_with_a_leading_minus(option, position, bad,
                                                                       negative):
    base, name, size = option
    values = ["-0.1" if negative else "0.1"] * size
    values[2] = "1"  # a start depth of 1 m below the surface, a small thrust elsewhere
    values[position] = bad
    text = run_bad(lambda d: [*base, name, ",".join(values)], {})
    assert name in text and ",".join(values) in text


def test_negative_vectors_work_as_typed(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["simulate", "--thrust", "-0.8,-0.8,-0.8,-0.8,-0.1,-0.1", "--start",
                     "-1,-2,3,-10,-5,-90", "--velocity", "-0.1,0,0,0,0,-0.01",
                     "--duration", "1", "--out", "run"])
    assert code == 0, err.getvalue()
    assert (tmp_path / "run" / "trajectory.csv").is_file()


def test_a_plan_that_rises_through_the_surface_is_refused():
    mission = json.loads(json.dumps(MISSION1))
    mission["start"]["position_m"] = [0.0, 0.0, 0.5]
    mission["segment"][0].update(motion="heave", amount=-1.0)  # 1 m up from 0.5 m deep
    text = run_bad(lambda d: ["mission", "check", str(d / "m.toml")], {"m.toml": mission})
    assert "rises above the surface" in text and "segment 1" in text


@pytest.mark.parametrize("args", [["dvf", "--actuated", ""], ["dvf", "--failed-thrusters", ""],
                                  ["plan", "--from", "0,0,1,0,0,0", "--to", "1,0,1,0,0,0",
                                   "--failed-thrusters", "", "--out", "o"]])
def test_an_empty_list_is_refused_not_taken_as_the_default(args, tmp_path, monkeypatch, capsys):
    """An empty value is a mistake (found by benchmarks/fuzz_cli.py), not "option absent"."""
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "= '': expected comma-separated numbers" in err
    assert list(tmp_path.iterdir()) == []
