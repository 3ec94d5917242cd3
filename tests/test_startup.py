"""`geoauv --help` and `geoauv SUB --help` import no heavy package (the start-up stays fast;
the time itself is measured in benchmarks/bench_startup.py, not asserted here): building the
parser and printing any command's help imports the standard library and geoauv only."""

import json
import subprocess
import sys

import pytest

from geoauv import options
from geoauv.control.lqr import Weights

HEAVY = {"numpy", "numba", "scipy", "sympy", "matplotlib", "toppra", "casadi", "aiohttp",
         "asyncio", "dask", "tqdm"}
# Standard-library packages too slow to import for a help text (asyncio: 0.03-0.05 s).
HEAVY_STDLIB = {"asyncio"}


@pytest.mark.parametrize("command", [[], ["mission", "run"], ["mission", "fly"], ["plan"],
                                     ["dvf"], ["connection"], ["identify", "vehicle"],
                                     ["robust"], ["station"], ["simulate"], ["vehicle"]])
def test_help_imports_no_heavy_package(command):
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "geoauv", *command,
                           "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "usage: geoauv" in proc.stdout
    imported = {line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines()}
    assert not imported & HEAVY, sorted(imported & HEAVY)


EVERY_HELP = """
import contextlib, io, json, sys
before = set(sys.modules)
from geoauv.cli import build_parser, command_paths, main
found = {}
for words in command_paths(build_parser()):
    with contextlib.redirect_stdout(io.StringIO()) as text:
        code = main([*words, "--help"])
    new = {name.partition(".")[0] for name in set(sys.modules) - before}
    foreign = sorted(n for n in new if n != "geoauv" and (
        n not in sys.stdlib_module_names or n in set(sys.argv[1:])))
    found[" ".join(words)] = [code, text.getvalue().startswith("usage: geoauv"), foreign]
print(json.dumps(found))
"""


def test_every_help_imports_the_standard_library_and_geoauv_only():
    """In one fresh process: the parser, then `--help` of every command and sub-command it
    holds, nested ones included (`mission run`, `identify decay`, `dvf check`, ...); after
    each, every package imported since the process began is geoauv's or the standard
    library's (and not asyncio)."""
    proc = subprocess.run([sys.executable, "-c", EVERY_HELP, *HEAVY_STDLIB],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    found = json.loads(proc.stdout)
    assert {"", "mission run", "mission fly", "identify decay", "dvf check", "vehicle list",
            "log export", "station", "robust"} <= set(found)
    assert {words: result for words, result in found.items() if result != [0, True, []]} == {}


def test_version():
    proc = subprocess.run([sys.executable, "-m", "geoauv", "--version"], capture_output=True,
                          text=True)
    from importlib.metadata import version

    assert proc.returncode == 0 and proc.stdout.strip() == f"geoauv {version('geoauv')}"


def test_the_help_texts_defaults_are_the_librarys():
    assert options.DEFAULT_LQR_SCALES == tuple(getattr(Weights(), f) for f in Weights.FIELDS)
    from geoauv.control.flight import FlightSettings

    assert options.FLIGHT_RTOL == FlightSettings().rtol  # mission run --rtol's help
    from geoauv.commands.robust_cmd import DASK_CONNECT_S, DASK_WORKERS_S
    from geoauv.robust.cluster import DaskOptions

    assert (DASK_CONNECT_S, DASK_WORKERS_S) == (DaskOptions("local").connect_s,
                                                DaskOptions("local").workers_s)
