"""Hostile files, options and hosts (issue 24): one line and exit 2, never a traceback, a hang
or an exhausted machine — TOML nesting and size, CSV encodings, output paths, Ctrl-C, escape
codes, Dask addresses, silent servers and schedulers without workers.

Every crafted input is made here. Times asserted are "no hang" bounds on a loaded machine;
the figures are measured in benchmarks/bench_hostile.py.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from importlib import resources
from pathlib import Path

import pytest

from geoauv.cli import build_parser, main, options_by_dest
from geoauv.errors import InputError, escaped
from geoauv.robust.cluster import DaskOptions, connected

UNCERTAINTY = Path(__file__).resolve().parents[1] / "vehicles" / "lauv-uncertainty.toml"
NESTED = {  # 1.2 kB of TOML that used to be a 3000-line RecursionError traceback
    "arrays": "a = " + "[" * 600 + "]" * 600 + "\n",
    "inline tables": "a = " + "{b = " * 200 + "1" + "}" * 200 + "\n",
    "dotted header": "[" + ".".join(["a"] * 600) + "]\n",
}
TOML_READERS = {  # a command that reads the file F (a TOML file of its kind)
    "vehicle": ["vehicle", "show", "F"],
    "mission": ["mission", "check", "F"],
    "decay": ["identify", "decay", "F"],
    "uncertainty": ["robust", "mission1", "--uncertainty", "F", "--samples", "1", "--out", "o"],
    "maneuver map": ["vehicle-sim", "--maneuvers", "F", "--listen", "127.0.0.1:0"],
}


def run(argv: list[str], capsys) -> tuple[int, str]:
    capsys.readouterr()
    code = main(argv)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return code, err


@pytest.mark.parametrize("reader", sorted(TOML_READERS))
@pytest.mark.parametrize("form", sorted(NESTED))
def test_deep_nesting_is_one_line_in_every_reader(tmp_path, capsys, monkeypatch, reader, form):
    monkeypatch.chdir(tmp_path)
    Path("f.toml").write_text(NESTED[form])
    code, err = run([a.replace("F", "f.toml") for a in TOML_READERS[reader]], capsys)
    assert code == 2 and "f.toml" in err and "nested deeper than 16 levels" in err
    assert sorted(os.listdir()) == ["f.toml"]


def test_a_huge_toml_file_is_refused_before_parsing(tmp_path, capsys) -> None:
    big = tmp_path / "big.toml"
    with big.open("wb") as handle:  # 100 MiB: a valid TOML comment line of 100 MiB
        handle.write(b"#" + b"x" * (100 * 2**20) + b"\n")
    start = time.process_time()
    code, err = run(["vehicle", "show", str(big)], capsys)
    assert code == 2 and "big.toml: larger than 4 MiB" in err
    assert time.process_time() - start < 5.0  # CPU time; the read stops at 4 MiB + 1 byte


@pytest.mark.parametrize("argv,name", [
    (["simulate", "--thrust-table", "u.csv", "--duration", "1", "--out", "o"], "u.csv"),
    (["identify", "decay", "d.toml"], "g.csv"),
])
def test_a_csv_that_is_not_utf8_is_one_line(tmp_path, capsys, monkeypatch, argv, name) -> None:
    monkeypatch.chdir(tmp_path)
    Path("u.csv").write_bytes(b"t,u_1,u_2,u_3,u_4,u_5,u_6\n0,0,0,0,0,0,0\n1,0,0,0,0,0,\xe9\n")
    Path("g.csv").write_bytes(b"time_s,rate_deg_s\n0,1\n0.01,\xe9\n")
    Path("d.toml").write_text('[experiment]\nvehicle = "lauv"\n[[record]]\naxis = "yaw"\n'
                              'data = "g.csv"\n')
    code, err = run(argv, capsys)
    assert code == 2 and name in err and "line 3" in err and "0xe9" in err
    assert "not UTF-8" in err and not Path("o").exists()


def test_an_empty_out_is_refused(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, err = run(["simulate", "--thrust", "0,0,0,0,0,0", "--duration", "1", "--out", ""],
                    capsys)
    assert code == 2 and "--out ''" in err and "expected a folder path" in err
    assert os.listdir() == []


def test_an_out_under_a_file_is_refused_before_the_work(tmp_path, capsys) -> None:
    """The same refusal as a read-only folder, in a form root cannot write through either
    (CI runs as root, where the read-only case below is skipped)."""
    (tmp_path / "notes.txt").write_text("the user's\n")
    start = time.process_time()
    code, err = run(["mission", "run", "mission1", "--out", str(tmp_path / "notes.txt" / "o")],
                    capsys)
    assert code == 2 and "cannot write there" in err
    assert time.process_time() - start < 5.0  # before the plan, not after it
    assert (tmp_path / "notes.txt").read_text() == "the user's\n"


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into a read-only folder")
def test_a_read_only_out_is_refused_before_the_work(tmp_path, capsys) -> None:
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o555)
    try:
        start = time.process_time()
        code, err = run(["mission", "run", "mission1", "--out", str(out)], capsys)
        assert code == 2 and "cannot write there" in err
        assert time.process_time() - start < 5.0  # before the plan, not after it
    finally:
        out.chmod(0o755)


def test_ctrl_c_is_one_line_exit_130_and_nothing_written(tmp_path, capsys, monkeypatch) -> None:
    import geoauv.simulate as simulate_module  # simulate_cmd imports it when it runs

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(simulate_module, "simulate", interrupted)
    code, err = run(["simulate", "--thrust", "0,0,0,0,0,0", "--duration", "1", "--out", "o"],
                    capsys)
    assert code == 130 and "interrupted (Ctrl-C)" in err
    assert os.listdir() == []  # no folder, no stage


def test_escape_codes_are_shown_not_obeyed(tmp_path, capsys) -> None:
    assert escaped("a\x1b[2Jb\r\n\x07\x9b\u202e") == "a\\x1b[2Jb\\x0d\\x0a\\x07\\x9b\\u202e"
    name = "\\u001b[2J\\u001b]0;owned\\u0007"  # TOML escapes: ESC [2J, ESC ]0; ... BEL
    path = tmp_path / "m.toml"
    mission1 = resources.files("geoauv") / "missions" / "mission1.toml"
    path.write_text(mission1.read_text().replace('vehicle = "lauv"', f'vehicle = "{name}"'))
    code, err = run(["mission", "check", str(path)], capsys)
    assert code == 2 and "\x1b" not in err and "\x07" not in err and "\\x1b[2J" in err
    assert "field 'mission.vehicle'" in err and "without control characters" in err
    vehicle = tmp_path / "v.toml"
    lauv = resources.files("geoauv") / "vehicles" / "lauv.toml"
    vehicle.write_text(lauv.read_text().replace('name = "lauv"', f'name = "{name}"', 1))
    code, err = run(["vehicle", "show", str(vehicle)], capsys)
    assert code == 2 and "\x1b" not in err and "without control characters" in err


# -- Dask -------------------------------------------------------------------------------
@pytest.mark.parametrize("options,pieces", [
    (DaskOptions("ucx://127.0.0.1:8786"), ["ucx://", "expected local, tcp://HOST:PORT or "
                                                     "tls://HOST:PORT"]),
    (DaskOptions("inproc://x"), ["inproc://x", "other schemes"]),
    (DaskOptions("tcp://10.1.2.3:8786"), ["plain tcp:// to another machine", "--dask-insecure",
                                          "pickles"]),
    (DaskOptions("tcp://head.example:8786"), ["plain tcp:// to another machine"]),
    (DaskOptions("tls://10.1.2.3:8786"), ["needs --dask-ca", "--dask-cert"]),
    (DaskOptions("tls://10.1.2.3:8786", ca="nope.pem", cert="nope.pem"),
     ["--dask-ca nope.pem: no such file"]),
    (DaskOptions("tcp://127.0.0.1:8786", ca="x.pem"),
     ["--dask tcp://127.0.0.1:8786: TLS files (--dask-ca/--dask-cert/--dask-key) are for a "
      "tls:// address only"]),
    (DaskOptions("local", key="k.pem"), ["--dask local: TLS files (--dask-ca/"]),
    (DaskOptions("tcp://127.0.0.1:8786", connect_s=float("inf")), ["--dask-timeout inf"]),
])
def test_dask_addresses_are_checked_before_any_work(options, pieces) -> None:
    """One line each: from Python it names DaskOptions' fields (``dask.ca = ...``), never an
    option; the CLI shows each field as its option (``--dask-ca ...``)."""
    with pytest.raises(InputError) as caught:
        options.check()
    shown = caught.value.shown(options_by_dest(build_parser()))
    for piece in pieces:
        assert piece in shown, shown
    assert "--" not in str(caught.value) and "dask." in str(caught.value)


def test_plain_tcp_is_fine_on_this_machine_or_when_asked() -> None:
    for address in ("tcp://127.0.0.1:8786", "tcp://localhost:8786", "tcp://[::1]:8786"):
        DaskOptions(address).check()
    DaskOptions("tcp://10.1.2.3:8786", insecure=True).check()


def test_robust_refuses_a_remote_plain_scheduler_in_one_line(tmp_path, capsys) -> None:
    robust = ["robust", "mission1", "--samples", "1", "--uncertainty", str(UNCERTAINTY)]
    code, err = run([*robust, "--dask", "tcp://10.1.2.3:8786", "--out", str(tmp_path / "o")],
                    capsys)
    assert code == 2 and "--dask tcp://10.1.2.3:8786" in err and "--dask-insecure" in err
    code, err = run([*robust, "--dask", "ucx://h:1", "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "ucx://h:1" in err and not (tmp_path / "o").exists()


@pytest.fixture
def silent_server():
    """A TCP server that accepts connections and never says a word."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    server.settimeout(0.2)
    accepted, stop = [], threading.Event()

    def serve() -> None:
        while not stop.is_set():
            try:
                accepted.append(server.accept()[0])
            except OSError:
                pass

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}", accepted
    stop.set()
    thread.join()
    for conn in accepted:
        conn.close()
    server.close()


def test_a_silent_server_is_given_up_after_the_timeout(silent_server) -> None:
    address, accepted = silent_server
    start = time.monotonic()
    with pytest.raises(InputError) as caught, connected(DaskOptions(address, connect_s=1.0), 1):
        pass
    assert time.monotonic() - start < 10.0  # 1 s asked (+1 s of grace), not > 150 s
    assert accepted and "cannot connect to the scheduler within 1 s" in str(caught.value)
    assert "(dask.connect_s)" in str(caught.value)  # the field; the CLI shows the option:
    assert "(--dask-timeout)" in caught.value.shown(options_by_dest(build_parser()))


def test_a_scheduler_without_workers_is_given_up(tmp_path) -> None:
    from distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=False, protocol="tcp://", host="127.0.0.1",
                      dashboard_address=None) as cluster:
        options = DaskOptions(cluster.scheduler_address, connect_s=10.0, workers_s=1.0)
        start = time.monotonic()
        with pytest.raises(InputError) as caught, connected(options, 1):
            pass
        assert time.monotonic() - start < 20.0
    assert "no worker joined the scheduler within 1 s (dask.workers_s)" in str(caught.value)
    shown = caught.value.shown(options_by_dest(build_parser()))
    assert shown.startswith(f"--dask {options.address}: no worker joined the scheduler within "
                            "1 s (--dask-wait-workers)")


# -- accepted input that would run away --------------------------------------------------
LAUV_TEXT = (resources.files("geoauv") / "vehicles" / "lauv.toml").read_text()
THRUSTER = LAUV_TEXT[LAUV_TEXT.index("[[thruster]]"):LAUV_TEXT.index("[[thruster]]", LAUV_TEXT
                                                                    .index("[[thruster]]") + 1)]


def vehicle_file(path: Path, old: str = "", new: str = "", extra: str = "") -> Path:
    assert old in LAUV_TEXT
    path.write_text(LAUV_TEXT.replace(old, new, 1) + extra)
    return path


@pytest.mark.parametrize("old,new,pieces", [
    ("mass_kg = 2.268", "mass_kg = 1e-300", ["mass.mass_kg", "1e-300", "at least 0.001 kg"]),
    ("translational_kg = [4.0021, 4.3360, 7.4976]", "translational_kg = [4.0021, 4.3360, 1e-200]",
     ["metric.translational_kg", "at least 0.001 kg"]),
    # condition number 7.4976 / 1e-8 = 7.5e8 > 1e8 (the hand figure: the largest and the
    # smallest diagonal entries of a diagonal G)
    ("rotational_kg_m2 = [0.0153, 0.2213, 0.0178]", "rotational_kg_m2 = [1e-8, 0.2213, 0.0178]",
     ["metric.rotational_kg_m2", "condition number", "7.5e+08", "nearly singular"]),
])
def test_vehicle_values_that_would_run_away_are_refused(tmp_path, capsys, old, new, pieces):
    code, err = run(["vehicle", "show", str(vehicle_file(tmp_path / "v.toml", old, new))],
                    capsys)
    assert code == 2
    for piece in pieces:
        assert piece in err, err


def test_a_nearly_singular_full_metric_is_refused(tmp_path, capsys) -> None:
    # G = diag(4, 4, 7.5, 0.0153, 0.2213, 0.0178) with rows 1 and 2 made nearly equal:
    # [[4, 4 - 1e-9], [4 - 1e-9, 4]] has eigenvalues 8 - 1e-9 and 1e-9: condition 8e9
    rows = [[4.0, 4.0 - 1e-9, 0, 0, 0, 0], [4.0 - 1e-9, 4.0, 0, 0, 0, 0], [0, 0, 7.5, 0, 0, 0],
            [0, 0, 0, 0.0153, 0, 0], [0, 0, 0, 0, 0.2213, 0], [0, 0, 0, 0, 0, 0.0178]]
    matrix = "matrix = [" + ", ".join(str(r) for r in rows) + "]"
    path = vehicle_file(tmp_path / "v.toml", "translational_kg = [4.0021, 4.3360, 7.4976]\n"
                        "rotational_kg_m2 = [0.0153, 0.2213, 0.0178]", matrix)
    start = time.process_time()
    code, err = run(["simulate", "--vehicle", str(path), "--thrust", "0,0,0,0,0,0",
                     "--duration", "1", "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "metric.matrix" in err and "condition number" in err
    assert time.process_time() - start < 5.0 and not (tmp_path / "o").exists()


def test_thruster_counts_are_bounded(tmp_path, capsys) -> None:
    path = vehicle_file(tmp_path / "v.toml", extra="\n" + "".join(
        THRUSTER.replace('name = "vertical_front_starboard"', f'name = "extra{k}"')
        for k in range(1000)))  # 1006 thrusters: mission check used to run > 150 s
    start = time.process_time()
    code, err = run(["mission", "check", "mission1", "--vehicle", str(path)], capsys)
    assert code == 2 and "field 'thruster' = '1006 tables'" in err and "1 to 16" in err
    assert time.process_time() - start < 5.0


def test_a_thrust_curve_is_bounded(tmp_path, capsys) -> None:
    power = ", ".join(str(-100 + 200 * k / 1999) for k in range(2000))
    text = LAUV_TEXT
    start = text.index("thrust_curve_power")
    line_end = text.index("\n", start)
    path = tmp_path / "v.toml"
    path.write_text(text[:start] + f"thrust_curve_power = [{power}]" + text[line_end:])
    code, err = run(["vehicle", "show", str(path)], capsys)
    assert code == 2 and "thrust_curve" in err


def test_a_vehicle_of_seven_thrusters_is_carried_to_the_link(tmp_path, capsys,
                                                              monkeypatch) -> None:
    """Issue 27 lifted issue 24's six-motor limit (the wide frames carry up to 16 powers): a
    seven-thruster vehicle gets as far as the link, whose refusal is the one line; nothing is
    written."""
    monkeypatch.chdir(tmp_path)
    seven = vehicle_file(tmp_path / "v7.toml", extra="\n" + THRUSTER.replace(
        'name = "vertical_front_starboard"', 'name = "seventh"'))
    for argv in (["station", "--link", "tcp://127.0.0.1:9", "--vehicle", str(seven),
                  "--http", "127.0.0.1:0"],
                 ["mission", "fly", "mission1", "--vehicle", str(seven), "--link",
                  "tcp://127.0.0.1:9", "--http", "127.0.0.1:0", "--out", "fly"]):
        code, err = run(argv, capsys)
        assert code == 2 and "thrusters" not in err and "127.0.0.1:9" in err, (argv, err)
    assert sorted(os.listdir()) == ["v7.toml"]  # no recording, no --out


def test_a_stiff_vehicle_stops_the_simulation_in_one_line(tmp_path, capsys) -> None:
    # condition 2.3e7 (allowed) but a roll time constant of 1e-7 / 1e8 = 1e-15 s: the step
    # size collapses; the integration stops at its step budget instead of running for hours
    path = vehicle_file(tmp_path / "s.toml", "rotational_kg_m2 = [0.0153, 0.2213, 0.0178]",
                        "rotational_kg_m2 = [1e-7, 0.2213, 0.0178]")
    text = path.read_text()
    drag = text.index("rotational_kg_m2", text.index("[drag]"))
    path.write_text(text[:drag] + "rotational_kg_m2 = [1e8, 1e8, 1e8]" +
                    text[text.index("\n", drag):])
    start = time.process_time()
    code, err = run(["simulate", "--vehicle", str(path), "--thrust", "0.1,0,0,0,0.1,0",
                     "--duration", "10", "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "the step size collapsed" in err and "250000 steps for 10 s" in err
    assert time.process_time() - start < 60.0 and not (tmp_path / "o").exists()


@pytest.mark.parametrize("rate", ["1e12", "-1e300", "1.5e4"])
def test_huge_finite_gyro_rates_are_one_line(tmp_path, capsys, monkeypatch, rate) -> None:
    monkeypatch.chdir(tmp_path)
    Path("g.csv").write_text("time_s,rate_deg_s\n# spin-down\n0,5\n0.01," + rate + "\n")
    Path("d.toml").write_text('[experiment]\nvehicle = "lauv"\n[[record]]\naxis = "yaw"\n'
                              'data = "g.csv"\n')
    code, err = run(["identify", "decay", "d.toml"], capsys)
    assert code == 2 and f"g.csv: line 4: rate_deg_s = '{rate}'" in err
    assert "expected a number in [-10000, 10000] (deg/s" in err
