"""identify decay --from-log: yaw releases cut out of a station recording (MCAP) made by the
virtual LAUV flying the known synthetic vehicle (D6 = 0.0020 kg m^2), then fitted and checked."""

import json
from pathlib import Path

import pytest

from geoauv.cli import main
from geoauv.identify.fromlog import records_from_log
from geoauv.identify.synthetic import TRUE_DRAG, write_recording
from geoauv.vehicle import Vehicle

TRUTH = Path("examples/identify/lauv-truth.toml").resolve()


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("log") / "s.mcap"
    return write_recording(path, Vehicle.load(TRUTH), seed=3, schedule=((0.5, 3.0, 6.0),))


def test_release_found_from_the_commanded_powers(session) -> None:
    (record,) = records_from_log(session, [(0.0, 9.5)])
    assert record.axis == 2 and "release at 3.500 s" in record.name
    assert record.time[0] == 0.0 and record.time.size == pytest.approx(600, abs=2)
    assert record.noise_source.startswith("50 still samples")


def test_recording_identified_end_to_end(session, capsys) -> None:
    assert main(["identify", "decay", "--from-log", str(session), "--window", "0,9.5",
                 "--vehicle", str(TRUTH), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["passed"]
    d6 = next(p for p in data["parameters"] if p["name"] == "D6")
    assert d6["interval95"][0] <= TRUE_DRAG[5] <= d6["interval95"][1]


def test_bad_windows_are_one_line(session, capsys) -> None:
    for argv, message in ((["--window", "0,0.45"], "no commanded power"),
                          (["--window", "3,1"], "T0 < T1"),
                          (["--window", "100,200"], "expected a window inside the recording"),
                          ([], "needs one or more --window")):
        assert main(["identify", "decay", "--from-log", str(session), "--vehicle", str(TRUTH),
                     *argv]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1
    assert main(["identify", "decay", "--window", "0,1"]) == 2
    assert "need --from-log" in capsys.readouterr().err
