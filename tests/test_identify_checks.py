"""Fits that check themselves: every bad-data case of issue 17 ends in a refusal (exit 1 with
the reason and the numbers) or a flagged result, never a confident number; good data passes.

Records are short (3 s at 50 Hz after 0.5 s held still) and made from the known synthetic
vehicle (examples/identify/lauv-truth.toml) with the gyro noise of the examples.
"""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from geoauv.cli import main
from geoauv.identify.checks import runs_z
from geoauv.identify.decay import Record, ballasted, fit_decay, load_decay, simulate_record
from geoauv.vehicle import Vehicle

EXAMPLES = Path("examples/identify").resolve()
TRUTH = EXAMPLES / "lauv-truth.toml"
RATE = 50.0  # Hz


def _true_rate(axis: int, start: float, seconds: float, vehicle: Vehicle | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    vehicle = ballasted(vehicle or Vehicle.load(TRUTH))
    t = np.arange(0.0, seconds + 1e-9, 1.0 / RATE)
    rec = Record(name="x", axis=axis, release_angle=np.radians(start) if axis < 2 else 0.0,
                 time=t, rate=t * 0, bias=0.0)
    return t, np.degrees(simulate_record(vehicle, rec, np.radians(start) if axis == 2
                                         else 0.0))


def _write(folder: Path, name: str, t: np.ndarray, rate: np.ndarray, axis: str,
           angle: float | None, seed: int = 0, extra: str = "") -> Path:
    rng = np.random.default_rng(seed)
    still = np.arange(-0.5, -1e-9, 1.0 / RATE)
    times = np.concatenate((still, t))
    truth = np.concatenate((np.zeros(still.size), rate))
    reading = np.round(truth + 0.8 + 0.3 * rng.standard_normal(truth.size))
    rows = ["# test record", "time_s,rate_deg_s"] + [f"{a:.3f},{b:.0f}"
                                                     for a, b in zip(times, reading, strict=True)]
    (folder / name).write_text("\n".join(rows) + "\n")
    angle_line = f"release_angle_deg = {angle}\n" if angle is not None else ""
    toml = folder / (name + ".toml")
    toml.write_text(f'[experiment]\nvehicle = "{TRUTH}"\n{extra}[[record]]\naxis = "{axis}"\n'
                    f'data = "{name}"\n{angle_line}')
    return toml


def _refused(capsys, path: Path, *words: str) -> str:
    assert main(["identify", "decay", str(path)]) == 1
    err = capsys.readouterr().err
    for word in words:
        assert word in err, err
    return err


def test_good_short_roll_record_passes(tmp_path, capsys) -> None:
    t, rate = _true_rate(0, 30.0, 3.0)
    path = _write(tmp_path, "roll.csv", t, rate, "roll", 30.0)
    assert main(["identify", "decay", str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["passed"] and not data["accepted"]
    d4 = next(p for p in data["parameters"] if p["name"] == "D4")
    assert d4["interval95"][0] <= 0.0012 <= d4["interval95"][1]  # the synthetic truth


def test_pure_noise_roll_record_is_named_and_refused(tmp_path, capsys) -> None:
    t = np.arange(0.0, 3.0, 1.0 / RATE)
    path = _write(tmp_path, "noise.csv", t, t * 0, "roll", 30.0)
    _refused(capsys, path, "roll (noise.csv)", "no decay signal")


def test_pure_noise_yaw_record_is_refused(tmp_path, capsys) -> None:
    t = np.arange(0.0, 3.0, 1.0 / RATE)
    path = _write(tmp_path, "yaw.csv", t, t * 0, "yaw", None)
    _refused(capsys, path, "yaw (yaw.csv)", "no decay signal")


def test_spin_that_never_decays_is_refused(tmp_path, capsys) -> None:
    t = np.arange(0.0, 3.0, 1.0 / RATE)
    path = _write(tmp_path, "spin.csv", t, np.full(t.size, 40.0), "yaw", None)
    err = _refused(capsys, path, "yaw (spin.csv)", "no decay signal")
    assert "374" not in err


def test_time_stamp_jump_is_refused_and_accept_marks_it(tmp_path, capsys) -> None:
    t, rate = _true_rate(0, 30.0, 3.0)
    t = t + np.where(t > 1.0, 1.0, 0.0)  # the stamps jump by 1 s, the samples run on
    path = _write(tmp_path, "jump.csv", t, rate, "roll", 30.0)
    _refused(capsys, path, "jump of 1.02 s", "noise")
    assert main(["identify", "decay", str(path), "--accept", "--json",
                 "--plot", str(tmp_path / "d.png")]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["accepted"] and not data["passed"]
    assert (tmp_path / "d.png").stat().st_size > 10000


@pytest.mark.parametrize("start_mm", [1.0, 30.0])
def test_buoyancy_offset_found_from_any_start(tmp_path, start_mm) -> None:
    truth = Vehicle.load(TRUTH)
    t, rate = _true_rate(0, 30.0, 3.0, truth)
    path = _write(tmp_path, "roll.csv", t, rate, "roll", 30.0,
                  extra="fit_buoyancy_offset = true\n")
    cb = truth.center_of_buoyancy
    start = replace(truth, center_of_buoyancy=(cb[0], cb[1], -start_mm / 1000))
    fit = fit_decay(load_decay(path, start))
    low, high = fit.interval[fit.names.index("z_B")]
    assert low <= cb[2] <= high
    low, high = fit.interval[fit.names.index("D4")]
    assert low <= 0.0012 <= high
    assert not [c for c in fit.checks if c.failed]


def test_runs_test_by_hand() -> None:
    # + + - - + : 3 runs; n+ = 3, n- = 2: mean 2*3*2/5 + 1 = 3.4, var 2.4*1.4/4 = 0.84
    runs, mean, z = runs_z(np.array([1.0, 2.0, -1.0, -3.0, 0.5]))
    assert (runs, mean) == (3, pytest.approx(3.4))
    assert z == pytest.approx((3 - 3.4) / np.sqrt(0.84))


BAD_TRIALS = ("\n[[axis.surge.trial]]\nweight = 1.0\nfall_time_s = inf\ntension = [0.4]\n"
              "\n[[axis.surge.trial]]\nweight = 1.0\nfall_time_s = 600\ntension = [0.4]\n"
              "\n[[axis.surge.trial]]\nweight = 1.0\nfall_time_s = 0.3\ntension = [0.4]\n")


def test_impossible_tow_trials_are_flagged_and_dropped_one_by_one(tmp_path, capsys) -> None:
    path = tmp_path / "tow.toml"
    path.write_text((EXAMPLES / "lauv-drag-tow.toml").read_text() + BAD_TRIALS)
    base = ["identify", "drag-tow", str(path), "--vehicle", str(TRUTH)]
    assert main(base) == 1
    err = capsys.readouterr().err
    assert "surge:9" in err and "never reached the floor" in err
    assert "surge:10" in err and "C_D = " in err and "fall time 600 s" in err
    assert "surge:11" in err and "below the drag-free fall time" in err
    assert main(base + ["--drop", "surge:9", "--drop", "surge:10", "--json"]) == 1
    assert "surge:11" in capsys.readouterr().err
    assert main(base + ["--drop", "surge:9", "--drop", "surge:10", "--drop", "surge:11",
                        "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    surge = data["axes"][0]
    assert len(surge["trials"]["used"]) == 8 and 0 < surge["interval95"][0]
    assert main(base + ["--drop", "surge:99"]) == 2
    assert "--drop surge:99" in capsys.readouterr().err


def test_accepted_vehicle_file_is_marked(tmp_path, capsys) -> None:
    for name in ("lauv-components.toml",):
        (tmp_path / name).write_text((EXAMPLES / name).read_text())
    (tmp_path / "tow.toml").write_text((EXAMPLES / "lauv-drag-tow.toml").read_text()
                                       + BAD_TRIALS)
    (tmp_path / "p.toml").write_text('[vehicle]\nname = "x"\n[sources]\ncomponents = '
                                     '"lauv-components.toml"\ndrag_tow = "tow.toml"\n')
    out = tmp_path / "x.toml"
    assert main(["identify", "vehicle", str(tmp_path / "p.toml"), "--out", str(out)]) == 1
    assert not out.exists() and "not written" in capsys.readouterr().err
    assert main(["identify", "vehicle", str(tmp_path / "p.toml"), "--out", str(out),
                 "--accept"]) == 0
    text = out.read_text()
    assert "ACCEPTED DESPITE FAILED CHECKS" in text and "surge:9" in text
    assert Vehicle.load(out).name == "x"


def test_buoyancy_offset_fixed_2mm_off_is_refused(tmp_path) -> None:
    truth = Vehicle.load(TRUTH)
    t, rate = _true_rate(0, 30.0, 3.0, truth)
    path = _write(tmp_path, "roll.csv", t, rate, "roll", 30.0)
    cb = truth.center_of_buoyancy
    wrong = replace(truth, center_of_buoyancy=(cb[0], cb[1], cb[2] + 0.002))
    fit = fit_decay(load_decay(path, wrong))
    failed = {c.name for c in fit.checks if c.failed}
    assert "noise" in failed  # the model cannot follow the record: not a confident number


def test_csv_errors_give_the_file_line_counting_comments(tmp_path, capsys) -> None:
    (tmp_path / "r.csv").write_text("# a comment\ntime_s,rate_deg_s\n# another\n0,1\n0.01,x\n")
    (tmp_path / "d.toml").write_text('[experiment]\nvehicle = "lauv"\n[[record]]\n'
                                     'axis = "roll"\nrelease_angle_deg = 20\ndata = "r.csv"\n')
    assert main(["identify", "decay", str(tmp_path / "d.toml")]) == 2
    err = capsys.readouterr().err
    assert "line 5: rate_deg_s = 'x'" in err and err.count("\n") == 1
