"""Every error line names four things: the file or option, the field, the value given and what
was expected (issue 11, point 10) — checked on a table of representative bad inputs, at least
one per sub-command and per kind of file (vehicle, mission, plan, obstacles, uncertainty,
maneuver map, pad profile, identification files, CSV tables, recordings).

Each case runs ``geoauv`` in-process in a fresh folder and asserts: exit code 2, exactly one
line on stderr, no traceback, nothing written, and that the line contains each expected piece
(the file or option, the field, the offending value, the expectation). The pieces are written
here from the input, not copied from the program's output.
"""

import ast
import contextlib
import io
import math
import os
import re
import tomllib
from collections.abc import Iterator
from importlib import resources
from pathlib import Path

import pytest

from geoauv.cli import main
from geoauv.errors import GeoauvError, InputError, attributed
from tests.tomlgen import replaced, to_toml

LAUV = tomllib.loads((resources.files("geoauv") / "vehicles" / "lauv.toml").read_text())
MISSION1 = tomllib.loads((resources.files("geoauv") / "missions" / "mission1.toml").read_text())
EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "identify"
TOW = tomllib.loads((EXAMPLES / "lauv-drag-tow.toml").read_text())
HEADER = "t,u_1,u_2,u_3,u_4,u_5,u_6"
DECAY = '[experiment]\nvehicle = "lauv"\n[[record]]\naxis = "yaw"\ndata = "g.csv"\n'
PLAN = ["plan", "--from", "0,0,1,0,0,0", "--to", "1,0,1,0,0,0", "--out", "o"]
RUN = ["mission", "run", "mission1", "--out", "o"]
SIM = ["simulate", "--thrust", "0,0,0,0,0,0", "--duration", "1", "--out", "o"]


def toml(doc: dict) -> str:
    return to_toml(doc) + "\n"


# (case id, argv, files written first, pieces the line must contain)
CASES = [
    # vehicle files, through several commands
    ("vehicle show: mass", ["vehicle", "show", "v.toml"],
     {"v.toml": toml(replaced(LAUV, ("mass", "mass_kg"), math.nan))},
     ["v.toml", "mass.mass_kg", "nan", "expected a positive number"]),
    ("connection: drag", ["connection", "--vehicle", "v.toml"],
     {"v.toml": toml(replaced(LAUV, ("drag", "rotational_kg_m2", 1), math.inf))},
     ["v.toml", "drag.rotational_kg_m2", "inf", "expected 3"]),
    ("connection: unknown vehicle", ["connection", "--vehicle", "nope"], {},
     ["--vehicle", "nope", "expected a file or one of", "lauv, lauv-as-built"]),
    ("simulate: thruster direction", [*SIM[:-2], "--vehicle", "v.toml", "--out", "o"],
     {"v.toml": toml(replaced(LAUV, ("thruster", 1, "direction", 0), math.nan))},
     ["v.toml", "thruster[2].direction", "nan", "expected 3 numbers"]),
    # simulate options and thrust tables (CSV)
    ("simulate: --duration", ["simulate", "--thrust", "0,0,0,0,0,0", "--duration", "inf",
                              "--out", "o"], {}, ["--duration", "inf", "expected a positive"]),
    ("simulate: --thrust count", ["simulate", "--thrust", "0,0,0,0,0", "--duration", "1",
                                  "--out", "o"], {}, ["--thrust", "0,0,0,0,0", "expected 6"]),
    ("simulate: --start above", [*SIM, "--start", "0,0,-1,0,0,0"], {},
     ["--start", "z = -1", "expected z >= 0"]),
    ("simulate: samples", ["simulate", "--thrust", "0,0,0,0,0,0", "--duration", "3000",
                           "--sample-rate", "1000", "--out", "o"], {},
     ["--duration", "--sample-rate", "3000", "1000", "expected at most"]),
    ("simulate: --out is a file", [*SIM[:-1], "afile"], {"afile": "keep"},
     ["--out", "afile", "expected a folder"]),
    ("thrust table: bad cell", ["simulate", "--thrust-table", "u.csv", "--duration", "1",
                                "--out", "o"],
     {"u.csv": f"{HEADER}\n0,0,0,0,0,0,0\n\n1,0,0,x,0,0,0\n"},
     ["u.csv", "line 4", "u_3", "'x'", "expected a finite number"]),
    ("thrust table: over the limit", ["simulate", "--thrust-table", "u.csv", "--duration", "1",
                                      "--out", "o"],
     {"u.csv": f"{HEADER}\n0,0,0,0,0,0,0\n1,0,0,0,0,0,9\n"},
     ["u.csv", "line 3", "u_6", "9", "expected a number in [-1.5, 1.5]"]),
    ("thrust table: header after blanks", ["simulate", "--thrust-table", "u.csv",
                                           "--duration", "1", "--out", "o"],
     {"u.csv": "\n\nt,u1\n"}, ["u.csv", "line 3", "header", "t,u1", f"expected '{HEADER}'"]),
    ("thrust table: times", ["simulate", "--thrust-table", "u.csv", "--duration", "1",
                             "--out", "o"],
     {"u.csv": f"{HEADER}\n1,0,0,0,0,0,0\n0.5,0,0,0,0,0,0\n"},
     ["u.csv", "line 3", "t = 0.5", "expected times that increase"]),
    # dvf
    ("dvf: all thrusters failed", ["dvf", "--failed-thrusters", "1,2,3,4,5,6"], {},
     ["--failed-thrusters", "1, 2, 3, 4, 5, 6", "expected at most 5"]),
    ("dvf: --actuated", ["dvf", "--actuated", "0,3"], {},
     ["--actuated", "0,3", "expected 2 whole numbers in [1, 6]"]),
    ("dvf check: zero field", ["dvf", "check", "--xi", "0,0,0,0,0,0"], {},
     ["--xi", "0.0, 0.0", "expected a non-zero field"]),
    ("dvf check: nan", ["dvf", "check", "--xi", "nan,0,0,0,0,0"], {},
     ["--xi", "nan,0,0,0,0,0", "expected 6 numbers"]),
    ("dvf: --tol", ["dvf", "--tol", "1"], {}, ["--tol", "'1'", "expected a number in"]),
    ("dvf: --tol of the families", ["dvf", "--tol", "1e-3"], {},
     ["--tol 0.001", "without check", "expected dvf check"]),
    ("dvf: catalogue of a scenario", ["dvf", "--catalogue", "--actuated", "1,2"], {},
     ["--catalogue", "--actuated 1,2", "expected no scenario"]),
    ("dvf check: a scenario each side", ["dvf", "--actuated", "1,2", "check", "--thrusters",
                                         "--xi", "1,0,0,0,0,0"], {},
     ["--actuated 1,2", "--thrusters", "expected one of"]),
    # mission files
    ("mission check: duration", ["mission", "check", "m.toml"],
     {"m.toml": toml(replaced(MISSION1, ("segment", 0, "duration_s"), math.inf))},
     ["m.toml", "segment[1].duration_s", "inf", "expected a positive number"]),
    ("mission check: formula", ["mission", "check", "m.toml"],
     {"m.toml": toml(replaced(MISSION1, ("segment", 0, "reparameterization"), "u**2"))},
     ["m.toml", "segment[1].reparameterization", "u**2", "expected"]),
    ("mission check: vehicle", ["mission", "check", "m.toml"],
     {"m.toml": toml(replaced(MISSION1, ("mission", "vehicle"), "nope"))},
     ["m.toml", "mission.vehicle", "nope", "expected a file or one of"]),
    ("mission check: failed thrusters", ["mission", "check", "m.toml"],
     {"m.toml": toml(replaced(MISSION1, ("mission", "failed_thrusters"), [1, 2, 3, 4, 5, 6]))},
     ["m.toml", "mission.failed_thrusters", "1, 2, 3, 4, 5, 6", "expected at most 5"]),
    ("mission check: infeasible", ["mission", "check", "m.toml"],
     {"m.toml": toml(replaced(MISSION1, ("segment", 0, "amount"), 200.0))},
     ["m.toml", "segment 1", "thruster 5", "t = ", "beyond its limit -1.5 N"]),
    ("mission check: motion and twist", ["mission", "check", "m.toml"],
     {"m.toml": toml(replaced(MISSION1, ("segment", 0, "twist"), [0.1, 0, 0, 0, 0, 0]))},
     ["m.toml", "segment[1]", "'motion' and 'twist'", "expected exactly one of"]),
    ("mission check: unknown", ["mission", "check", "nope"], {},
     ["mission 'nope'", "expected a file or one of", "mission1, mission2, mission3"]),
    # flight options (mission run, plan)
    ("mission run: --rate 0", [*RUN, "--rate", "0", "--control", "pd"], {},
     ["--rate 0", "--control pd", "expected --control open"]),
    ("mission run: --lqr-scales", [*RUN, "--lqr-scales", "1,1,1,1,0,1"], {},
     ["--lqr-scales", "thrust_n", "0.0", "expected a positive number"]),
    ("mission run: --lqr-scales 1e300", [*RUN, "--lqr-scales", "1e300,1,1,1,1,1"], {},
     ["--lqr-scales", "1e300,1,1,1,1,1", "expected 6 numbers in [0, 1e+06]"]),
    ("mission run: --tolerance", [*RUN, "--tolerance", "0,1"], {},
     ["--tolerance", "0,1", "expected 2 positive numbers"]),
    ("mission run: --noise", [*RUN, "--noise", "-1,0"], {}, ["--noise", "-1,0", "expected 2"]),
    ("mission run: --latency", [*RUN, "--latency", "20"], {},
     ["--latency", "'20'", "expected a number in [0, 10]"]),
    ("mission run: --truth", [*RUN, "--truth", "nope.toml"], {},
     ["--truth", "nope.toml", "no such vehicle file"]),
    ("mission run: --control", [*RUN, "--control", "mpc"], {},
     ["--control", "'mpc'", "choose from"]),
    # an option the flight asked for does not use is refused, not silently ignored
    ("mission run: --imu on truth feedback", [*RUN, "--imu", "imu3"], {},
     ["--imu imu3", "--feedback truth", "expected --feedback onboard"]),
    ("mission run: onboard open loop", [*RUN, "--control", "open", "--feedback", "onboard"],
     {}, ["--feedback onboard", "--control open", "expected --control lqr or pd"]),
    ("mission run: open-loop latency", [*RUN, "--control", "open", "--latency", "0.1"], {},
     ["--control open", "--latency 0.1", "expected --control lqr or pd"]),
    ("mission run: open-loop noise", [*RUN, "--control", "open", "--noise", "0.01,1"], {},
     ["--control open", "--noise 0.01,1", "expected --control lqr or pd"]),
    ("mission run: open-loop gain", [*RUN, "--control", "open", "--disturbance-gain", "0.5"],
     {}, ["--control open", "--disturbance-gain 0.5", "expected --control lqr or pd"]),
    ("mission run: open compared with open", [*RUN, "--control", "open", "--compare-open"],
     {}, ["--compare-open", "--control open", "expected --control lqr or pd"]),
    ("mission run: PD with LQR scales", [*RUN, "--control", "pd", "--lqr-scales",
                                         "1,1,1,1,1,1"], {},
     ["--control pd", "--lqr-scales 1,1,1,1,1,1", "expected --control lqr"]),
    ("mission run: PD with a gain", [*RUN, "--control", "pd", "--disturbance-gain", "0.5"],
     {}, ["--control pd", "--disturbance-gain 0.5", "expected --control lqr"]),
    ("mission run: onboard with --noise", [*RUN, "--feedback", "onboard", "--noise", "0.01,1"],
     {}, ["--noise 0.01,1", "--feedback onboard", "expected --feedback truth"]),
    ("mission run: --predict, no latency", [*RUN, "--predict"], {},
     ["--predict", "without --latency", "expected --latency S > 0"]),
    ("mission run: --margin-gains, no delay", [*RUN, "--margin-gains"], {},
     ["--margin-gains", "without --latency or --jitter", "expected a delay"]),
    ("mission run: --seed, nothing random", [*RUN, "--seed", "5"], {},
     ["--seed 5", "nothing random", "expected --jitter, --noise or --feedback onboard"]),
    ("mission run: --beyond-margin, no latency", [*RUN, "--beyond-margin"], {},
     ["--beyond-margin", "without an LQR latency", "expected --control lqr with --latency"]),
    ("mission run: --robust --beyond-margin", [*RUN, "--robust", "u.toml", "--success", "0.5",
                                               "--beyond-margin"], {},
     ["--robust with --beyond-margin", "expected none of them"]),
    ("mission run: --sample-rate at 20 Hz", [*RUN, "--sample-rate", "50"], {},
     ["--sample-rate 50", "--rate 20", "expected --rate 0"]),
    ("mission run: proof's --tolerance", [*RUN, "--rate", "0", "--control", "open",
                                          "--tolerance", "abc"], {},
     ["--tolerance", "abc", "expected comma-separated numbers"]),
    ("mission run: --robust with --rtol", [*RUN, "--robust", "u.toml", "--success", "0.5",
                                           "--rtol", "1e-6"], {},
     ["--robust with --rtol", "expected none of them"]),
    ("mission run: --robust, imu on truth", [*RUN, "--robust", "u.toml", "--success", "0.5",
                                             "--imu", "imu3"], {},
     ["--imu imu3", "--feedback truth", "expected --feedback onboard"]),
    ("plan: --total-time, time objective", [*PLAN, "--total-time", "40"], {},
     ["--total-time 40", "--objective time", "expected --objective energy"]),
    ("plan: collocation with --truth", [*PLAN, "--method", "collocation", "--truth",
                                        "lauv-as-built"], {},
     ["--method collocation", "--truth lauv-as-built", "expected none of them"]),
    ("plan: collocation, energy", [*PLAN, "--method", "collocation", "--objective", "energy",
                                   "--rate", "0"], {},
     ["--method collocation", "--rate 0", "--objective energy", "expected none of them"]),
    ("plan: goal is start", ["plan", "--from", "0,0,1,0,0,0", "--to", "0,0,1,0,0,0",
                             "--out", "o"], {}, ["--to", "0.0, 0.0, 1.0", "expected a goal"]),
    ("plan: all thrusters failed", [*PLAN, "--failed-thrusters", "1,2,3,4,5,6"], {},
     ["--failed-thrusters", "1, 2, 3, 4, 5, 6", "expected at most 5"]),
    ("plan: --thrust-margin", [*PLAN, "--thrust-margin", "1"], {},
     ["--thrust-margin", "'1'", "expected a number in [0, 0.99]"]),
    ("plan: --total-time", [*PLAN, "--objective", "energy", "--total-time", "0.5"], {},
     ["--total-time", "0.5", "expected at least"]),
    ("plan: --profile", [*PLAN, "--profile", "x"], {}, ["--profile", "'x'", "choose from"]),
    ("obstacles: field", [*PLAN, "--obstacles", "ob.toml"],
     {"ob.toml": '[[obstacle]]\nname = "r"\nkind = "box"\nmin_m = [0, 0, 0]\n'
                 'max_m = [nan, 1, 1]\n'},
     ["ob.toml", "obstacle[1].max_m", "nan", "expected 3 numbers in [-1e+09, 1e+09] (m)"]),
    ("plan: --sample-rate", [*PLAN, "--sample-rate", "inf"], {},
     ["--sample-rate", "'inf'", "expected a positive number <= 1000 (Hz)"]),
    ("obstacles: empty file", [*PLAN, "--obstacles", "ob.toml"], {"ob.toml": ""},
     ["--obstacles", "ob.toml", "empty", "expected [[obstacle]] tables"]),
    ("obstacles: missing file", [*PLAN, "--obstacles", "nope.toml"], {},
     ["--obstacles", "nope.toml", "no such file"]),
    # a plan file (plan.toml, as `plan` writes it) through robust
    ("robust: plan file", ["robust", "p.toml", "--samples", "2", "--uncertainty",
                           str(Path(__file__).resolve().parents[1] / "vehicles" /
                               "lauv-uncertainty.toml"), "--out", "o"],
     {"p.toml": toml(replaced(MISSION1, ("start", "euler_deg", 1), 1e12))},
     ["p.toml", "start.euler_deg", "1000000000000.0", "expected 3 numbers"]),
    # uncertainty files and robust options
    ("uncertainty: sigma", ["robust", "mission1", "--samples", "2", "--uncertainty",
                            "u.toml", "--out", "o"],
     {"u.toml": '[parameter."metric.m1"]\ndistribution = "normal"\nsigma = nan\n'
                'scale = "log10"\n'},
     ["u.toml", "parameter.metric.m1.sigma", "nan", "expected a positive number"]),
    ("uncertainty: distribution", ["robust", "mission1", "--samples", "2", "--uncertainty",
                                   "u.toml", "--out", "o"],
     {"u.toml": '[parameter."metric.m1"]\ndistribution = "beta"\nsigma = 1\n'
                'scale = "log10"\n'},
     ["u.toml", "parameter.metric.m1.distribution", "beta", "expected 'normal' or"]),
    ("uncertainty: metric below zero", ["robust", "mission1", "--samples", "2",
                                        "--uncertainty", "u.toml", "--out", "o"],
     {"u.toml": '[parameter."metric.m1"]\ndistribution = "uniform"\nrange = [-1e3, -9e2]\n'
                'scale = "absolute"\n'},  # m1 + x < 0 for every draw
     ["u.toml", "sample 0", "parameter.metric.", "not positive definite", "expected spreads"]),
    ("robust: --imu on truth feedback", ["robust", "mission1", "--samples", "2",
                                         "--uncertainty", "u.toml", "--imu", "imu3",
                                         "--out", "o"], {},
     ["--imu imu3", "--feedback truth", "expected --feedback onboard"]),
    ("robust: open-loop latency", ["robust", "mission1", "--samples", "2", "--uncertainty",
                                   "u.toml", "--control", "open", "--latency", "0.1",
                                   "--out", "o"], {},
     ["--control open", "--latency 0.1", "expected --control lqr or pd"]),
    ("robust: onboard with --noise", ["robust", "mission1", "--samples", "2", "--uncertainty",
                                      "u.toml", "--feedback", "onboard", "--noise", "0.01,1",
                                      "--out", "o"], {},
     ["--noise 0.01,1", "--feedback onboard", "expected --feedback truth"]),
    ("robust: --dask-timeout, no --dask", ["robust", "mission1", "--samples", "2",
                                           "--uncertainty", "u.toml", "--dask-timeout", "5",
                                           "--out", "o"], {},
     ["--dask-timeout 5", "no --dask", "expected --dask tcp://HOST:PORT or tls://HOST:PORT"]),
    ("robust: --dask local, wait", ["robust", "mission1", "--samples", "2", "--uncertainty",
                                    "u.toml", "--dask", "local", "--dask-wait-workers", "5",
                                    "--dask-insecure", "--out", "o"], {},
     ["--dask-wait-workers 5", "--dask-insecure", "--dask local", "expected --dask tcp://"]),
    ("robust: --samples", ["robust", "mission1", "--samples", "0", "--uncertainty", "u.toml",
                           "--out", "o"], {}, ["--samples", "'0'", "expected a whole number"]),
    ("robust: --from-identified", ["robust", "mission1", "--samples", "2",
                                   "--from-identified", "lauv", "--out", "o"], {},
     ["--from-identified", "lauv", "[uncertainty]"]),
    # identification files and their CSV records
    ("decay CSV: bad cell", ["identify", "decay", "d.toml"],
     {"d.toml": DECAY, "g.csv": "# a comment\n\ntime_s,rate_deg_s\n0,1\n# note\n1,x\n"},
     ["g.csv", "line 6", "rate_deg_s", "'x'", "expected a finite number"]),
    ("decay CSV: header", ["identify", "decay", "d.toml"],
     {"d.toml": DECAY, "g.csv": "# a comment\n\ntime,rate\n0,1\n"},
     ["g.csv", "line 3", "header", "time,rate", "expected time_s,rate_deg_s"]),
    ("decay CSV: times", ["identify", "decay", "d.toml"],
     {"d.toml": DECAY, "g.csv": "# c\ntime_s,rate_deg_s\n0,1\n# c\n0,2\n"},
     ["g.csv", "line 5", "time_s = 0", "expected a time after"]),
    ("decay file: axis", ["identify", "decay", "d.toml"],
     {"d.toml": DECAY.replace('"yaw"', '"heave"'), "g.csv": "time_s,rate_deg_s\n"},
     ["d.toml", "record[0].axis", "heave", "expected roll, pitch or yaw"]),
    ("decay: --window", ["identify", "decay", "--from-log", "x.mcap", "--window", "2,1"],
     {"x.mcap": "x"}, ["--window", "2,1", "expected T0 < T1"]),
    ("decay: --window beyond the recording", ["identify", "decay", "--from-log",
                                              str(EXAMPLES / "decay-session.mcap"),
                                              "--vehicle", "lauv", "--window", "0,1e9"], {},
     ["decay-session.mcap", "--window 0,1e+09", "expected a window inside the recording"]),
    ("drag-tow: --friction", ["identify", "drag-tow", str(EXAMPLES / "lauv-drag-tow.toml"),
                              "--friction", "nan"], {},
     ["--friction", "'nan'", "expected a number in [0"]),
    ("drag-tow: tension", ["identify", "drag-tow", "t.toml"],
     {"t.toml": toml(replaced(TOW, ("axis", "surge", "trial", 0, "tension", 0), 1e12))},
     ["t.toml", "axis.surge.trial[0].tension", "1000000000000.0", "<= 1e+09"]),
    ("drag-tow: --drop", ["identify", "drag-tow", str(EXAMPLES / "lauv-drag-tow.toml"),
                          "--drop", "surge:99"], {}, ["--drop", "surge:99", "expected AXIS:N"]),
    ("components: shape", ["identify", "added-mass", "c.toml"],
     {"c.toml": '[[component]]\nname = "a"\nshape = "ball"\n'},
     ["c.toml", "component[0].shape", "ball", 'expected "box" or "cylinder"']),
    ("project: missing file", ["identify", "vehicle", "nope.toml", "--out", "v.toml"], {},
     ["nope.toml", "no such"]),
    ("synthesize: --seed", ["identify", "synthesize", "--seed", "-1", "--out", "o"], {},
     ["--seed", "'-1'", "expected a whole number in [0, 4294967295]"]),
    # station programs, their files and recordings
    ("vehicle-sim: --listen", ["vehicle-sim", "--listen", "127.0.0.1:99999"], {},
     ["--listen", "127.0.0.1:99999", "expected HOST:PORT with a port"]),
    ("vehicle-sim: --seed, no jitter", ["vehicle-sim", "--listen", "127.0.0.1:0", "--seed",
                                        "3"], {},
     ["--seed 3", "without --jitter", "expected --jitter S > 0"]),
    ("maneuver map: button", ["vehicle-sim", "--listen", "127.0.0.1:0", "--maneuvers",
                              "mm.toml"],
     {"mm.toml": '[buttons]\na = 99\n[keys]\n[[maneuver]]\nname = "x"\n'},
     ["mm.toml", "buttons.a", "99", "expected a button index"]),
    ("pad profile: index", ["station", "--link", "tcp://127.0.0.1:1", "--http",
                            "127.0.0.1:0", "--pad-profile", "p.toml"],
     {"p.toml": "[surge]\nindex = 9\n"},
     ["--pad-profile", "p.toml", "surge.index", "9", "expected a pad axis"]),
    ("station: --link", ["station", "--link", "foo://x", "--http", "127.0.0.1:0"], {},
     ["--link", "foo://x", "expected tcp://HOST:PORT"]),
    ("station: --record exists", ["station", "--link", "tcp://127.0.0.1:1", "--http",
                                  "127.0.0.1:0", "--record", "p.mcap"], {"p.mcap": "keep"},
     ["--record", "p.mcap", "--force"]),
    ("mission fly: --link port", ["mission", "fly", "mission1", "--link",
                                  "tcp://127.0.0.1:99999", "--out", "o", "--http",
                                  "127.0.0.1:0"], {},
     ["--link", "tcp://127.0.0.1:99999", "expected tcp://HOST:PORT with a port"]),
    ("mission fly: --margin-gains, no delay", ["mission", "fly", "mission1", "--link",
                                               "tcp://127.0.0.1:1", "--out", "o", "--http",
                                               "127.0.0.1:0", "--margin-gains"], {},
     ["--margin-gains", "without --latency or --jitter", "expected a delay"]),
    ("replay: not a recording", ["replay", "x.mcap", "--http", "127.0.0.1:0"],
     {"x.mcap": "garbage"}, ["x.mcap", "not an MCAP recording"]),
    ("replay: --speed", ["replay", "x.mcap", "--speed", "0", "--http", "127.0.0.1:0"],
     {"x.mcap": "garbage"}, ["--speed", "'0'", "expected a positive number"]),
    ("log export: missing", ["log", "export", "nope.mcap", "--out", "o"], {},
     ["nope.mcap", "no such recording"]),
]


def snapshot(folder: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(folder)): p.read_bytes() if p.is_file() else None
            for p in folder.rglob("*")}


@pytest.mark.parametrize(("argv", "files", "pieces"), [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_the_error_line_names_source_field_value_and_expectation(argv, files, pieces,
                                                                  tmp_path):
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    before = snapshot(tmp_path)
    err = io.StringIO()
    cwd = os.getcwd()
    try:
        os.chdir(tmp_path)
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(argv)
    finally:
        os.chdir(cwd)
    line = err.getvalue()
    assert code == 2, line
    assert line.count("\n") == 1 and line.endswith("\n") and "Traceback" not in line, line
    missing = [piece for piece in pieces if piece not in line]
    assert not missing, f"{line!r} lacks {missing}"
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("scales", ["1,2,3", "nan,1,1,1,1,1", "-1,1,1,1,1,1"])
def test_a_bad_lqr_scales_value_names_the_option_once(scales, tmp_path, capsys, monkeypatch):
    """--lqr-scales X: one line naming the option once (it read "--lqr-scales X:
    --lqr-scales = 'X': ..."), for mission run and mission fly, before any work."""
    monkeypatch.chdir(tmp_path)
    for argv in ([*RUN, "--lqr-scales", scales],
                 ["mission", "fly", "mission1", "--link", "tcp://127.0.0.1:1", "--http",
                  "127.0.0.1:0", "--out", "o", "--lqr-scales", scales]):
        assert main(argv) == 2
        line = capsys.readouterr().err
        assert line.count("\n") == 1 and line.count("--lqr-scales") == 1, line
        assert scales in line


def test_one_case_per_sub_command():
    """The table reaches every sub-command the parser knows."""
    from geoauv.cli import build_parser

    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices  # noqa: SLF001
    covered = {c[1][0] for c in CASES}
    assert set(commands) <= covered, set(commands) - covered


def test_a_source_is_attached_once_and_survives_pickling():
    """The innermost source wins; a library error without one gets the caller's."""
    import pickle

    with pytest.raises(InputError) as caught:
        with attributed("--outer"), attributed("--inner"):
            raise InputError("x = 1: expected 2")
    assert str(caught.value) == "--inner: x = 1: expected 2"
    with pytest.raises(GeoauvError) as caught:
        with attributed("--outer"):
            raise GeoauvError("field 'a' = 1: expected 2", source="f.toml")
    assert str(caught.value) == "f.toml: field 'a' = 1: expected 2"
    copy = pickle.loads(pickle.dumps(caught.value))
    assert str(copy) == str(caught.value) and copy.source == "f.toml"
    from geoauv.planner import Unreachable  # a subclass with other arguments

    error = Unreachable("no route", None)
    error.source = "--to 1,0,1,0,0,0"
    copy = pickle.loads(pickle.dumps(error))
    assert type(copy) is Unreachable and str(copy) == str(error) and copy.nearest is None


def test_library_errors_name_their_field_and_the_cli_shows_the_option():
    """A library function names its parameter and value (Python users never read an option
    they did not type); the CLI shows the option the value came from, with the same value."""
    from geoauv.station.links import open_link

    with pytest.raises(InputError) as caught:
        open_link("foo://x", None, None)
    assert str(caught.value).startswith("link = 'foo://x': expected tcp://HOST:PORT")
    assert "--link" not in str(caught.value)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["station", "--link", "foo://x", "--http", "127.0.0.1:0"])
    assert code == 2
    assert err.getvalue().startswith("geoauv: error: --link foo://x: expected tcp://HOST:PORT")


# Library modules whose errors still begin with a command-line option (issue 25, point 5: to be
# given fields as above). A module leaves this list when it is converted; none may join it.
def _option_texts(node: ast.AST) -> list[str]:
    """The string constants under ``node`` that name a command-line option (``--force``)."""
    return [c.value for c in ast.walk(node) if isinstance(c, ast.Constant)
            and isinstance(c.value, str) and re.search(r"(^|[\s(/'\"])--[a-z]", c.value)]


def _error_parts(tree: ast.AST) -> Iterator[ast.AST]:
    """What becomes an error line: raised expressions, ``...Error(...)`` calls and values
    assigned to an error's ``source``."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Raise) and node.exc is not None:
            yield node.exc
        elif isinstance(node, ast.Call) and getattr(node.func, "id", "").endswith("Error"):
            yield node
        elif isinstance(node, ast.Assign) and any(
                getattr(t, "attr", None) == "source" for t in node.targets):
            yield node.value


def test_no_library_module_raises_errors_that_name_options():
    """Library errors name their fields and values (and the other fields they mention); the
    CLI shows them as options (errors.py). An option spelled in a library error's text, its
    source included, is found here: a check of the AST, so a keyword (source="--x") or a
    message split over lines is found too."""
    root = Path(__file__).resolve().parents[1] / "src" / "geoauv"
    naming = {}
    for path in root.rglob("*.py"):
        rel = path.relative_to(root).as_posix()
        if rel.startswith("commands/") or rel in ("cli.py", "errors.py"):
            continue
        found = [text for part in _error_parts(ast.parse(path.read_text()))
                 for text in _option_texts(part)]
        if found:
            naming[rel] = found
    assert not naming, naming


def test_the_check_finds_an_option_however_it_is_written():
    """The check above, on code written the ways that slipped past its regex before."""
    for code in ('raise InputError("x", source="--profile")',
                 'raise PlanError(f"{v}: try " "--method decoupling")',
                 'exc.source = f"--pad-profile {exc.source}"',
                 'e = DataFileError("add --force to replace it")'):
        assert [t for p in _error_parts(ast.parse(code)) for t in _option_texts(p)], code
    assert not [t for p in _error_parts(ast.parse('raise InputError("a tls:// address")'))
                for t in _option_texts(p)]


def test_an_error_shows_the_fields_it_mentions_as_options():
    """From Python an error names fields; the CLI line shows the field and every field it
    mentions as its option, whole words only ("predictor" stays)."""
    from geoauv.cli import build_parser, options_by_dest

    error = InputError("the predictor is the closed loop's: expected control lqr, without "
                       "predict", field="control", value="open", mentions=("control", "predict"))
    assert str(error) == ("control = 'open': the predictor is the closed loop's: expected "
                          "control lqr, without predict")
    assert error.shown(options_by_dest(build_parser())) == (
        "--control open: the predictor is the closed loop's: expected --control lqr, without "
        "--predict")


def test_every_field_option_is_an_option_the_parser_has():
    """FIELD_OPTIONS names real options (a renamed option would show a field as a stale one)."""
    from geoauv.cli import FIELD_OPTIONS, build_parser, options_by_dest

    by_dest = options_by_dest(build_parser())
    real = {option for dest, option in by_dest.items() if dest not in FIELD_OPTIONS}
    assert set(FIELD_OPTIONS.values()) <= real
    assert by_dest["link"] == "--link" and by_dest["disturbance_gain"] == "--disturbance-gain"
    error = InputError("expected a positive number of Hz", field="rate_hz", value=-1.0)
    assert error.as_option(by_dest[error.field]) == "--rate -1.0: expected a positive number of Hz"
    flag = InputError("needs --control lqr", field="predict", value=True)  # a flag: no value
    assert flag.as_option(by_dest["predict"]) == "--predict: needs --control lqr"


@pytest.mark.parametrize("argv", [
    [*RUN, "--learn-inertia"],  # truth feedback: nothing to learn from
    [*RUN, "--identified", "lauv-as-built"],  # the identified vehicle is onboard feedback's
    [*PLAN, "--control", "pd", "--feedback", "onboard", "--learn-inertia"],
])
def test_what_the_flight_settings_refuse_is_refused_before_the_planning(argv, tmp_path,
                                                                         monkeypatch, capsys):
    """FlightSettings' own refusals (--learn-inertia, --identified where the flight cannot
    use them) come before the plan is made (they came after it: 3 s of CPU for mission 3
    instead of 2, most of it the imports), as check_flight_args' do."""
    import geoauv.planner
    import geoauv.runner

    def planned(*_, **__):
        raise AssertionError("planned before the options were checked")

    monkeypatch.setattr(geoauv.runner, "plan_mission_ref", planned)
    monkeypatch.setattr(geoauv.planner, "plan_route", planned)
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    line = capsys.readouterr().err
    assert line.count("\n") == 1 and ("--learn-inertia" in line or "--identified" in line)
