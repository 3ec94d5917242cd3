"""`geoauv --help` and `geoauv SUB --help` import no heavy package (the start-up stays fast;
the time itself is measured in benchmarks/bench_startup.py, not asserted here)."""

import subprocess
import sys

import pytest

from geoauv import options
from geoauv.control.lqr import Weights

HEAVY = {"numba", "scipy", "sympy", "matplotlib", "toppra", "casadi", "aiohttp", "dask"}


@pytest.mark.parametrize("command", [[], ["mission", "run"], ["mission", "fly"], ["plan"],
                                     ["dvf"], ["connection"], ["identify", "vehicle"],
                                     ["robust"], ["station"], ["simulate"], ["vehicle"]])
def test_help_imports_no_heavy_package(command):
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "geoauv", *command,
                           "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "usage: geoauv" in proc.stdout
    imported = {line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines()}
    assert not imported & HEAVY, sorted(imported & HEAVY)


def test_version():
    proc = subprocess.run([sys.executable, "-m", "geoauv", "--version"], capture_output=True,
                          text=True)
    from importlib.metadata import version

    assert proc.returncode == 0 and proc.stdout.strip() == f"geoauv {version('geoauv')}"


def test_the_help_texts_defaults_are_the_librarys():
    assert options.DEFAULT_LQR_SCALES == tuple(getattr(Weights(), f) for f in Weights.FIELDS)
