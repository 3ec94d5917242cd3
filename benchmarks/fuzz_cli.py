"""Fuzz every geoauv sub-command and option with seeded random bad inputs (issue 11's audit,
repeatable).

Run: ``PYTHONPATH=$PWD/src .venv/bin/python benchmarks/fuzz_cli.py [COUNT_PER_COMMAND]``
(default 12). Each command has a table of its options and files, each with a kind (a number,
a vector of n numbers, thruster indices, a choice, an address, a link, a vehicle, mission,
obstacle, uncertainty, maneuver-map, pad-profile, identification or CSV file, a recording,
an output path, a flag given to a flight that does not use it); a case takes the command's
valid arguments and spoils one of them. Each case
runs in a forked child with a short time limit and is classified as in issue 11's table:

- one-line exit 2, and of those, whether the line **names** the option or file and the value
  (and, for a file, the field; for a CSV table, the file's own line number and the column);
- traceback (or an exit code other than 0 and 2), hang (time limit), multi-line exit 2;
- bad input accepted (exit 0; for a server, it started serving);
- output left or a file changed or destroyed (the working folder before and after);
- valid, exit 0 (a few valid cases guard against refusing good input) / valid refused.

Prints the table (Markdown) and every finding. The machine is shared: 12 per command take
about 10-20 minutes there.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import multiprocessing as mp
import os
import random
import shutil
import sys
import tempfile
import tomllib
from collections import Counter, defaultdict
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import geoauv.commands.station_cmd  # noqa: E402, F401  (imported once: fast forked children)
import geoauv.identify.project  # noqa: E402, F401
import geoauv.planner  # noqa: E402, F401
import geoauv.plots  # noqa: E402, F401
import geoauv.robust  # noqa: E402, F401
import geoauv.runner  # noqa: E402, F401
import geoauv.station.server  # noqa: E402, F401
import geoauv.station.virtual  # noqa: E402, F401
from geoauv.cli import build_parser, main  # noqa: E402
from geoauv.station.proportional import DEFAULT_PROFILE, profile_toml  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from tests.tomlgen import numeric_leaves, replaced, to_toml  # noqa: E402


def _shipped(folder: str, name: str) -> dict:
    return tomllib.loads((resources.files("geoauv") / folder / name).read_text())


LAUV = _shipped("vehicles", "lauv.toml")
MISSION1 = _shipped("missions", "mission1.toml")
MANEUVERS = _shipped("station", "maneuvers.toml")
PROFILE = tomllib.loads(profile_toml(DEFAULT_PROFILE))
UNCERTAINTY_FILE = ROOT / "vehicles" / "lauv-uncertainty.toml"
UNCERTAINTY = tomllib.loads(UNCERTAINTY_FILE.read_text())
OBSTACLES = {"obstacle": [{"name": "rock", "kind": "box", "min_m": [0.4, -0.5, 0.5],
                           "max_m": [0.6, -0.3, 0.7]}]}
EXAMPLES = ROOT / "examples" / "identify"
IDENT = {name: tomllib.loads((EXAMPLES / name).read_text())
         for name in ("lauv-drag-tow.toml", "lauv-decay.toml", "lauv-components.toml",
                      "lauv-project.toml")}
RECORDING = EXAMPLES / "decay-session.mcap"

# Values no numeric option accepts (every option has a finite bound below 1e12 and none
# accepts text); "--" is a missing value.
BAD_NUMS = ["nan", "inf", "-inf", "1e300", "-1e300", "1e12", "-1e12", "x", "", "0x10",
            "9" * 400, "1e", "--", "nan,1"]
BAD_FLOATS = [math.nan, math.inf, -math.inf, 1e300, -1e300, 1e12, -1e12]
BAD_CHOICES = ["x", "", "NAN", "open,lqr", "-1"]
BAD_ADDRESSES = ["127.0.0.1:99999", "x", ":", "127.0.0.1:-1", "[::1", "127.0.0.1:",
                 "127.0.0.1:1e3"]
BAD_LINKS = ["tcp://127.0.0.1:99999", "tcp://x", "foo://bar", "", "serial:///dev/nope",
             "tcp://127.0.0.1:1", "tcp://127.0.0.1:0", "nxt://floppy"]
BAD_FILE_KINDS = ["missing", "folder", "binary", "empty", "badtoml", "latin1"]
TIMEOUT_S = 60  # a hang; valid identification runs get longer
SERVER_S = 15  # a server that starts serving within this was given bad input it accepted


@dataclass
class Case:
    """One run: ``argv``; ``ok`` when the input is valid; ``names``: pieces the error line
    must contain (each a string or a tuple of alternative spellings)."""

    argv: list[str]
    ok: bool = False
    names: tuple = ()
    note: str = ""
    timeout: float = TIMEOUT_S


def spellings(value) -> tuple[str, ...]:
    """How a bad number may be written in a message: repr, %g, and in full."""
    if isinstance(value, str):
        return (value,)
    out = {repr(value), f"{value:g}", str(value)}
    if math.isfinite(value) and float(value).is_integer():
        out.add(str(int(value)))
    return tuple(out)


# -- building bad inputs ---------------------------------------------------------------------

def bad_file(kind: str, folder: Path, name: str) -> str:
    path = folder / name
    path.unlink(missing_ok=True)  # a copied example of that name
    if kind == "folder":
        path.mkdir()
    elif kind == "binary":
        path.write_bytes(bytes(random.randrange(256) for _ in range(64)))
    elif kind == "empty":
        path.write_text("")
    elif kind == "badtoml":
        path.write_text("[mission\nname = 1\n")
    elif kind == "latin1":
        path.write_bytes("name = \"caf\xe9\"\n".encode("latin-1"))
    return str(path)


def mutated_file(doc: dict, folder: Path, name: str) -> tuple[str, tuple, str]:
    """``doc`` with one random number spoiled, written to ``name``: (path, names, note)."""
    leaves = list(numeric_leaves(doc))
    path, value = random.choice(leaves), random.choice(BAD_FLOATS)
    key = next(k for k in reversed(path) if isinstance(k, str))
    (folder / name).write_text(to_toml(replaced(doc, path, value)) + "\n")
    note = f"{'.'.join(map(str, path))} = {value}"
    return str(folder / name), (name, key, spellings(value)), note


def file_case(doc: dict | None, folder: Path, name: str) -> tuple[str, tuple, str]:
    """A spoiled copy of ``doc`` (70 %) or a file that is not one at all."""
    if doc is not None and random.random() < 0.7:
        return mutated_file(doc, folder, name)
    kind = random.choice(BAD_FILE_KINDS)
    return bad_file(kind, folder, name), (name,), kind


def _g(text: str) -> str:
    """Numbers as %g writes them ("0,1e9" -> "0,1e+09"), the text itself if not numbers."""
    try:
        return ",".join(f"{float(v):g}" for v in text.split(","))
    except ValueError:
        return text


def vec(n: int) -> str:
    values = ["0.1"] * n
    if n >= 3:
        values[2] = "1"
    choice = random.random()
    if choice < 0.2:
        values = values[:-1]
    elif choice < 0.3:
        values = values + ["0"]
    else:
        values[random.randrange(n)] = random.choice(BAD_NUMS)
    return ",".join(values)


def thrust_csv(folder: Path) -> tuple[str, tuple, str]:
    """A thrust table with blank lines and one bad cell; the line must be the file's."""
    lines = ["t,u_1,u_2,u_3,u_4,u_5,u_6"]
    rows = random.randrange(2, 6)
    bad_row, column = random.randrange(rows), random.randrange(7)
    where = None
    for k in range(rows):
        lines += [""] * random.randrange(3)
        cells = [str(float(k))] + ["0"] * 6
        if k == bad_row:  # a time of 2 could be valid: times get only values never valid
            cells[column] = random.choice(BAD_NUMS[:10] + (["-5"] if column == 0 else
                                                            ["2", "-5"]))
            where = len(lines) + 1
        lines.append(",".join(cells))
    (folder / "u.csv").write_text("\n".join(lines) + "\n")
    col = "t" if column == 0 else f"u_{column}"
    return "u.csv", ("u.csv", f"line {where}", col), f"line {where} column {col}"


def decay_csv(folder: Path) -> tuple[str, tuple, str]:
    """A decay experiment whose gyro CSV has comments, blank lines and one bad cell."""
    lines = ["# gyro record", "", "time_s,rate_deg_s"]
    rows = random.randrange(3, 8)
    bad_row, column = random.randrange(rows), random.randrange(2)
    where = None
    for k in range(rows):
        if random.random() < 0.3:
            lines.append(random.choice(["", "# note"]))
        cells = [f"{0.01 * k:.2f}", "1.0"]
        if k == bad_row:
            cells[column] = random.choice(["nan", "inf", "x", "", "1,2"][: 4])
            where = len(lines) + 1
        lines.append(",".join(cells))
    (folder / "g.csv").write_text("\n".join(lines) + "\n")
    (folder / "d.toml").write_text('[experiment]\nvehicle = "lauv"\n[[record]]\n'
                                   'axis = "yaw"\ndata = "g.csv"\n')
    col = ("time_s", "rate_deg_s")[column]
    return str(folder / "d.toml"), ("g.csv", f"line {where}", col), f"line {where} {col}"


def _chunks() -> list[tuple[int, int]]:
    """Byte ranges of the example recording's chunks (their data is under a CRC; a flipped
    byte in a message index changes no message, so it is not counted as damage)."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    with RECORDING.open("rb") as handle:
        reader = StreamReader(handle, skip_magic=False, emit_chunks=True)
        start, out = handle.tell(), []
        for record in reader.records:
            if isinstance(record, Chunk):
                out.append((start, handle.tell()))
            start = handle.tell()
    return out


def hostile_recording(folder: Path) -> tuple[str, str]:
    """A crafted recording of issue 24 (a compression bomb or an odd message), and its kind."""
    sys.path.insert(0, str(ROOT))
    from tests.test_hostile_recordings import ODD, _bombs, mcap_file

    if random.random() < 0.3:
        kind, path = random.choice(sorted(_bombs(folder).items()))
        return str(path.rename(folder / "h.mcap")), f"bomb: {kind}"
    what, messages, _ = random.choice(ODD)
    return str(mcap_file(folder / "h.mcap", messages)), f"odd message: {what}"


def damaged_recording(folder: Path) -> str:
    """The example recording with one flipped byte in the messages of a chunk."""
    data = bytearray(RECORDING.read_bytes())
    low, high = random.choice(_chunks())
    at = random.randrange(high - (high - low) * 9 // 10, high)
    data[at] ^= 0xFF
    (folder / "d.mcap").write_bytes(bytes(data))
    return str(folder / "d.mcap")


# -- the commands: valid arguments and the kind of every option ------------------------------

FLIGHT = {"--rate": "num", "--latency": "num", "--jitter": "num", "--seed": "num",
          "--rtol": "num",
          "--sample-rate": "num", "--tolerance": ("vec", 2), "--noise": ("vec", 2),
          "--lqr-scales": ("vec", 6), "--control": "choice", "--feedback": "choice",
          "--imu": "choice", "--truth": "vehicle", "--rate 0": "continuous",
          "--identified": "vehicle", "--disturbance-gain": "num", "--learn-inertia": "misused"}
HTTP = {"--http": "addr", "--token": "token"}

COMMANDS: dict[str, tuple[list[str], dict]] = {
    "vehicle show": (["vehicle", "show", "@vehicle"], {"@vehicle": "vehicle-pos"}),
    "connection": (["connection"], {"--vehicle": "vehicle", "--basis": "choice"}),
    "dvf": (["dvf"], {"--actuated": ("idx", 6), "--failed-thrusters": ("idx", 6),
                      "--tol": "num", "--vehicle": "vehicle"}),
    "dvf check": (["dvf", "check", "--xi", "1,0,0,0,0,0"],
                  {"--xi": ("vec", 6), "--tol": "num", "--actuated": ("idx", 6),
                   "--vehicle": "vehicle"}),
    "simulate": (["simulate", "--thrust", "0,0,0,0,0,0", "--duration", "1", "--out", "@out"],
                 {"--duration": "num", "--rtol": "num", "--sample-rate": "num",
                  "--thrust": ("vec", 6), "--start": ("vec", 6), "--velocity": ("vec", 6),
                  "--vehicle": "vehicle", "--thrust-table": "thrust-csv", "--out": "out"}),
    "mission check": (["mission", "check", "@mission"],
                      {"@mission": "mission-pos", "--vehicle": "vehicle"}),
    "mission run": (["mission", "run", "mission1", "--out", "@out"],
                    {"@mission": "mission-pos", "--vehicle": "vehicle", "--out": "out",
                     **FLIGHT}),
    "plan": (["plan", "--from", "0,0,1,0,0,0", "--to", "1,0,1,0,0,0", "--out", "@out"],
             {"--from": ("vec", 6), "--to": ("vec", 6), "--failed-thrusters": ("idx", 6),
              "--objective": "choice", "--total-time": "energy-time", "--profile": "choice",
              "--thrust-margin": "num", "--obstacles": "obstacles", "--method": "choice",
              "--segment-duration": "num", "--vehicle": "vehicle", "--out": "out",
              **FLIGHT}),
    "robust": (["robust", "mission1", "--samples", "2", "--uncertainty",
                str(UNCERTAINTY_FILE), "--out", "@out"],
               {"--samples": "num", "--uncertainty": "uncertainty", "--from-identified":
                "vehicle", "--vehicle": "vehicle", "--truth": "vehicle", "--control":
                "choice", "--feedback": "choice", "--rate": "num", "--latency": "num",
                "--jitter": "num", "--noise": ("vec", 2),
                "--tolerance": ("vec", 2), "--seed": "num", "--workers": "num",
                "--paths": "num", "--dask": "dask", "@mission": "mission-pos",
                "--lqr-scales": ("vec", 6), "--imu": "choice", "--disturbance-gain": "num",
                "--learn-inertia": "misused", "--out": "out"}),
    "identify drag-tow": (["identify", "drag-tow", "@ident", "--vehicle",
                           str(EXAMPLES / "lauv-truth.toml")],
                          {"@ident": "lauv-drag-tow.toml", "--friction": "num",
                           "--model": "choice", "--drop": "drop", "--vehicle": "vehicle"}),
    "identify decay": (["identify", "decay", "@ident"],
                       {"@ident": "lauv-decay.toml", "@csv": "decay-csv",
                        "--from-log": "mcap", "--window": "window"}),
    "identify added-mass": (["identify", "added-mass", "@ident"],
                            {"@ident": "lauv-components.toml", "--compare": "vehicle",
                             "--method": "choice", "--mesh": "mesh"}),
    "identify vehicle": (["identify", "vehicle", "@ident", "--out", "@new"],
                         {"@ident": "lauv-project.toml", "--drop": "drop", "--out": "out"}),
    "identify synthesize": (["identify", "synthesize", "--out", "@out"],
                            {"--seed": "seed", "--components": "components", "--out": "out"}),
    "vehicle-sim": (["vehicle-sim", "--listen", "127.0.0.1:0"],
                    {"--listen": "addr", "--start": ("vec", 6), "--vehicle": "vehicle",
                     "--maneuvers": "maneuvers"}),
    "station": (["station", "--link", "@link", "--http", "127.0.0.1:0"],
                {"--link": "link", "--vehicle": "vehicle", "--maneuvers": "maneuvers",
                 "--record": "record", "--pad-profile": "pad-profile", "--tilt": "choice",
                 **HTTP}),
    "mission fly": (["mission", "fly", "mission1", "--link", "@link", "--out",
                     "@out", "--http", "127.0.0.1:0"],
                    {"@mission": "mission-pos", "--link": "link", "--vehicle": "vehicle",
                     "--maneuvers": "maneuvers", "--control": "choice", "--out": "out",
                     "--latency": "num", "--jitter": "num", "--lqr-scales": ("vec", 6),
                     "--identified": "vehicle", "--learn-inertia": "misused",
                     "--tilt": "choice", **HTTP}),
    "replay": (["replay", "@mcap", "--http", "127.0.0.1:0"],
               {"@mcap": "mcap", "--speed": "num", **HTTP}),
    "log export": (["log", "export", "@mcap", "--out", "@out"],
                   {"@mcap": "mcap", "--out": "out"}),
}
LINK = ["tcp://127.0.0.1:1"]  # a running virtual LAUV (main_fuzz starts one)
SERVERS = ("vehicle-sim", "station", "mission fly", "replay")
VALID = {  # a few valid runs per kind of command (must exit 0)
    "simulate": ["simulate", "--thrust", "-0.8,-0.6,0,0,0,0", "--start", "-1,-2,3,-10,-5,-90",
                 "--duration", "1", "--out", "@out"],
    "dvf": ["dvf", "--failed-thrusters", "5"],
    "mission check": ["mission", "check", "mission2"],
    "dvf check": ["dvf", "check", "--xi", "-1,0,0,0,0,0"],
}


def set_option(argv: list[str], option: str, value: str | None) -> list[str]:
    """``argv`` with ``option`` given ``value`` (replaced if present; a flag when None)."""
    out = list(argv)
    if option in out:
        k = out.index(option)
        del out[k:k + 2]
    return out + ([option] if value is None else [f"{option}={value}"] if value.startswith(
        "-") and value != "--" else [option, value])


def spoil(command: str, folder: Path) -> Case:
    """The command's valid arguments with one option or file spoiled."""
    base, options = COMMANDS[command]
    argv = [a.replace("@out", str(folder / "out")).replace("@new", str(folder / "new.toml"))
            .replace("@link", LINK[0]) for a in base]
    if "@ident" in argv:
        for item in EXAMPLES.iterdir():
            shutil.copy(item, folder / item.name)
        argv[argv.index("@ident")] = str(folder / options["@ident"])
    if "@mcap" in argv:
        shutil.copy(RECORDING, folder / "r.mcap")
        argv[argv.index("@mcap")] = str(folder / "r.mcap")
    if "@mission" in argv:
        argv[argv.index("@mission")] = "mission1"
    if "@vehicle" in argv:
        argv[argv.index("@vehicle")] = "lauv"
    option = random.choice(list(options))
    kind = options[option]
    return _spoiled(command, argv, option, kind, folder)


def _spoiled(command: str, argv: list[str], option: str, kind, folder: Path) -> Case:
    if isinstance(kind, tuple) and kind[0] == "vec":
        value = vec(kind[1])
        return Case(set_option(argv, option, value), names=(option, value))
    if isinstance(kind, tuple) and kind[0] == "idx":
        value = random.choice(["0", "7", "1,1", "x", "-1", "1.5", "", "1e300", "nan"])
        if option == "--failed-thrusters" and random.random() < 0.3:
            value = "1,2,3,4,5,6"
        return Case(set_option(argv, option, value), names=(option, value))
    if kind == "num":
        value = random.choice(BAD_NUMS)
        return Case(set_option(argv, option, value), names=(option,) if value == "--" else (
            option, value))
    if kind == "seed":
        value = random.choice(["-1", "x", "1.5", "1e300", "nan", str(2**64), "--"])
        return Case(set_option(argv, option, value), names=(option,) if value == "--" else (
            option, value))
    if kind == "energy-time":
        value = random.choice(BAD_NUMS + ["0.5"])
        argv = set_option(argv, "--objective", "energy")
        return Case(set_option(argv, option, value), names=(option,) if value == "--" else (
            option, value))
    if kind == "choice":
        value = random.choice(BAD_CHOICES)
        return Case(set_option(argv, option, value), names=(option, value))
    if kind == "misused":  # a flag given to a flight that does not use it
        flag = random.choice([["--control", "open"], ["--control", "pd"],
                              ["--feedback", "truth"], ["--imu", "imu3"]])
        if command == "mission fly" and flag[0] in ("--feedback", "--imu"):
            flag = ["--control", "pd"]  # mission fly: onboard feedback, the one-axis gyro
        argv = [*set_option(argv, *flag), option]
        if flag[0] == "--imu":
            argv = set_option(argv, "--feedback", "onboard")
        return Case(argv, names=(option,), note=" ".join(flag))
    if kind == "continuous":
        flag = random.choice([["--control", "lqr"], ["--control", "pd"], ["--quantize"],
                              ["--latency", "0.1"], ["--noise", "0.1,1"], ["--compare-open"],
                              ["--feedback", "onboard"]])
        argv = [*set_option(set_option(argv, "--rate", "0"), "--control", "open"), *flag]
        return Case(argv, names=("--rate 0", flag[0]))
    if kind == "addr":
        value = random.choice(BAD_ADDRESSES)
        return Case(set_option(argv, option, value), names=(option, value))
    if kind == "link":
        value = random.choice(BAD_LINKS)
        return Case(set_option(argv, option, value), names=(option, value) if value else (
            option,))
    if kind == "token":
        value = random.choice(["", "short", "1234567"])
        return Case(set_option(argv, option, value), names=(option,))  # a secret: not echoed
    if kind == "dask":
        value = random.choice(["tcp://127.0.0.1:1", "x://y", "local:5", "ucx://h:1",
                               "tcp://10.1.2.3:8786", "tls://10.1.2.3:8786"])
        return Case(set_option(argv, option, value), names=(option, value), timeout=120)
    if kind in ("vehicle", "vehicle-pos"):
        if random.random() < 0.15:
            value, names, note = "nope", (option, "nope") if kind == "vehicle" else (
                "nope",), "unknown name"
        else:
            value, names, note = file_case(LAUV, folder, "v.toml")
        if kind == "vehicle-pos":
            return Case([*argv[:2], value, *argv[3:]], names=names, note=note)
        if option == "--from-identified":
            argv = [a for a in argv if a != "--uncertainty" and a != str(UNCERTAINTY_FILE)]
        return Case(set_option(argv, option, value), names=names, note=note)
    if kind == "mission-pos":
        r = random.random()
        if r < 0.25:
            doc = json.loads(json.dumps(MISSION1))
            doc["segment"][0]["reparameterization"] = random.choice(
                ["__import__('os').system('touch PWNED')*0+3*u**2-2*u**3", "0*9**9**9",
                 "sqrt(u-2)", "u**u", "(" * 199 + "u" + ")" * 199, "E**(1e3*u)", "1/(u-1)",
                 "3*u**2-2*u**3 + 0*x", "3*u**2 - 2*u**3 + 1e-300*u**-100", "u**2"])
            (folder / "m.toml").write_text(to_toml(doc) + "\n")
            value, names, note = str(folder / "m.toml"), ("m.toml", "reparameterization"), \
                doc["segment"][0]["reparameterization"][:40]
        elif r < 0.35:
            value, names, note = "nope", ("nope",), "unknown name"
        else:
            value, names, note = file_case(MISSION1, folder, "m.toml")
        out = list(argv)
        out[1 if out[0] == "robust" else 2] = value
        return Case(out, names=names, note=note)
    if kind == "out":
        (folder / "afile").write_text("precious")
        value = random.choice([str(folder / "afile"), str(folder / "afile" / "sub")])
        if command == "identify vehicle":
            value = random.choice([str(folder), str(folder / "afile" / "x.toml")])
        return Case(set_option(argv, option, value), names=(option,), note=value)
    if kind == "thrust-csv":
        path, names, note = thrust_csv(folder)
        argv = [a for a in argv if a not in ("--thrust", "0,0,0,0,0,0")]
        return Case(set_option(argv, option, path), names=names, note=note)
    if kind == "decay-csv":
        path, names, note = decay_csv(folder)
        out = list(argv)
        out[2] = path
        return Case(out, names=names, note=note)
    if kind == "obstacles":
        value, names, note = file_case(OBSTACLES, folder, "ob.toml")
        return Case(set_option(argv, option, value), names=names, note=note)
    if kind == "uncertainty":
        value, names, note = file_case(UNCERTAINTY, folder, "u.toml")
        return Case(set_option(argv, option, value), names=names, note=note)
    if kind == "maneuvers":
        value, names, note = file_case(MANEUVERS, folder, "mm.toml")
        return Case(set_option(argv, option, value), names=names, note=note)
    if kind == "pad-profile":
        value, names, note = file_case(PROFILE, folder, "p.toml")
        valid = note in ("missing", "empty")  # where the page will save one / all defaults
        return Case(set_option(argv, option, value), names=() if valid else names, note=note,
                    ok=valid)
    if kind == "components":
        value, names, note = file_case(IDENT["lauv-components.toml"], folder, "c.toml")
        return Case(set_option(argv, option, value), names=names, note=note)
    if kind.endswith(".toml"):  # an identification file
        value, names, note = file_case(IDENT[kind], folder, kind)
        out = list(argv)
        out[2] = value
        return Case(out, names=names, note=note, timeout=180)
    if kind == "drop":
        value = random.choice(["surge:99", "x", "surge:0", "", "yaw:1", "surge:-1", ":"])
        return Case(set_option(argv, option, value), names=(option, value) if value else (
            option,))
    if kind == "window":
        value = random.choice([vec(2), "2,1", "5,5", "0,1e9", "-1,0.5"])
        argv = [*argv[:2], "--from-log", str(RECORDING), "--vehicle", "lauv", "--window",
                value]
        return Case(argv, names=(option, (value, _g(value))), timeout=180)
    if kind == "mesh":
        path = bad_file(random.choice(["missing", "binary", "empty", "folder"]), folder,
                        "hull.stl")
        argv = set_option(argv, "--method", "panel")
        return Case(set_option(argv, option, path), names=("hull.stl",))
    if kind == "record":
        (folder / "precious.mcap").write_text("precious")
        return Case(set_option(argv, option, str(folder / "precious.mcap")),
                    names=(option, "precious.mcap"))
    if kind == "mcap":
        draw = random.random()
        if draw < 0.3:
            path, names, note = damaged_recording(folder), ("d.mcap", "damaged"), "damaged"
        elif draw < 0.5:
            path, note = hostile_recording(folder)
            names = ("h.mcap",)
        else:
            note = random.choice(BAD_FILE_KINDS)
            path, names = bad_file(note, folder, "x.mcap"), ("x.mcap",)
        if option == "--from-log":
            out = [*argv[:2], "--from-log", path, "--vehicle", "lauv", "--window", "0,1"]
            return Case(out, names=names, note=note)
        out = list(argv)
        out[1 if out[0] == "replay" else 2] = path
        return Case(out, names=names, note=note)
    raise ValueError(f"no generator for {kind}")


# -- running a case ---------------------------------------------------------------------------

def child(argv, folder, err_path, out_path):
    os.chdir(folder)
    with open(err_path, "w") as err, open(out_path, "w") as out, \
            contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        except BaseException:
            import traceback

            traceback.print_exc()
            code = 99
        sys.stdout.flush()
    os._exit(code if isinstance(code, int) else 1)


def snapshot(folder: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
            for p in folder.rglob("*")}


def run_case(argv, folder: Path, timeout: float, server: bool):
    err_file = folder.parent / "err.txt"
    out_file = folder.parent / "out.txt"
    proc = mp.get_context("fork").Process(target=child, args=(argv, folder, err_file, out_file))
    proc.start()
    proc.join(SERVER_S if server else timeout)
    code = None
    if proc.is_alive():
        proc.kill()
        proc.join()
        served = "Ctrl-C" in out_file.read_text(errors="replace")
        code = "served" if served else "hang"
    text = err_file.read_text(errors="replace")
    return proc.exitcode if code is None else code, text


def names_all(line: str, names: tuple) -> bool:
    return all(any(s in line for s in ((n,) if isinstance(n, str) else n)) for n in names)


def classify(case: Case, code, text: str, changed: set[str], row: Counter) -> str | None:
    """Count the case in ``row``; the finding's kind (None when all is well)."""
    row["tried"] += 1
    finding = None
    if code == "hang":
        row["hang"] += 1
        finding = "hang"
    elif code == "served" and not case.ok:
        row["accepted"] += 1
        finding = "accepted (served)"
    elif code == "served" or (code == 0 and case.ok):
        row["valid, exit 0"] += 1
    elif "Traceback" in text or code not in (0, 2):
        row["traceback"] += 1
        finding = "traceback"
    elif code == 0:
        row["accepted"] += 1
        finding = "accepted"
    elif case.ok:
        row["valid refused"] += 1
        finding = "valid refused"
    elif text.count("\n") != 1:
        row["multi-line exit 2"] += 1
        finding = "multi-line"
    else:
        row["one-line exit 2"] += 1
        if names_all(text, case.names):
            row["names option/file and value"] += 1
        else:
            finding = "vague"
    if changed and not (code in (0, "served") and case.ok):
        row["output left / file changed"] += 1
        finding = finding or "output left"
    return finding


COLUMNS = ["tried", "one-line exit 2", "names option/file and value", "traceback", "hang",
           "accepted", "output left / file changed", "multi-line exit 2", "valid, exit 0",
           "valid refused"]


@contextlib.contextmanager
def virtual_vehicle():
    """A virtual LAUV on a free port, for the station programs' valid --link."""
    import socket
    import subprocess

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "geoauv", "vehicle-sim", "--listen",
                             f"127.0.0.1:{port}"], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    proc.stdout.readline()  # "virtual lauv listening on ..."
    LINK[0] = f"tcp://127.0.0.1:{port}"
    try:
        yield
    finally:
        proc.terminate()
        proc.wait(10)


def main_fuzz(count: int, only: list[str]) -> None:
    random.seed(20261215)
    table = defaultdict(Counter)
    findings = []
    for name in COMMANDS:
        cases = [(lambda d, n=name: spoil(n, d)) for _ in range(count)]
        if name in VALID:
            cases.append(lambda d, n=name: Case([a.replace("@out", str(d / "out"))
                                                 for a in VALID[n]], ok=True))
        if only and name not in only:
            for make in cases:  # keep the random stream the same for the other commands
                with tempfile.TemporaryDirectory() as tmp:
                    make(Path(tmp))
            continue
        print(name, file=sys.stderr, flush=True)
        for make in cases:
            with tempfile.TemporaryDirectory() as tmp:
                folder = Path(tmp) / "w"
                folder.mkdir()
                case = make(folder)
                before = snapshot(folder)
                code, text = run_case(case.argv, folder, case.timeout, name in SERVERS)
                after = snapshot(folder)
                changed = {k for k in set(before) | set(after) if before.get(k, 0) !=
                           after.get(k, 0)}
                finding = classify(case, code, text, changed, table[name])
                line = text.strip().splitlines()[-1:] if text.strip() else [""]
                print(f"   {code} {case.argv} {case.note} -> {line[0][:160]}", file=sys.stderr,
                      flush=True)
                if finding:
                    findings.append((name, finding, case.argv, case.note, case.names,
                                     text.strip()[-600:], sorted(changed)))
    print("| command | " + " | ".join(COLUMNS) + " |")
    print("|---" * (len(COLUMNS) + 1) + "|")
    total = Counter()
    for name, row in table.items():
        total.update(row)
        print(f"| {name} | " + " | ".join(str(row[c]) for c in COLUMNS) + " |")
    print("| **all** | " + " | ".join(f"**{total[c]}**" for c in COLUMNS) + " |")
    for f in findings:
        print(*f, sep="\n    ", end="\n\n")


if __name__ == "__main__":
    build_parser()
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("count", nargs="?", type=int, default=12,
                        help="bad inputs per command (default 12)")
    parser.add_argument("only", nargs="*", help="only these sub-commands (default all)")
    options = parser.parse_args()
    with virtual_vehicle():
        main_fuzz(options.count, options.only)
