"""geoauv.kernels: numba's start-up as a stage of its own, so that `mission run` reports the
plan's and the flight's own times (issue 22). Checked without a clock: after the start-up,
planning and flying mission 3 make numba load or compile nothing more."""

import subprocess
import sys

import pytest
from numba.core.dispatcher import Dispatcher

from geoauv import kernels

ALL = kernels.mission_kernels(20.0)


@pytest.mark.parametrize("name", ALL)
def test_every_named_kernel_is_a_cached_numba_kernel(name):
    """(Also that numba's cache index is still read where kernels.cached_signatures looks: the
    set-up, `make`, flies mission 3 and so caches every one of them.)"""
    dispatcher = kernels.kernel(name)
    assert isinstance(dispatcher, Dispatcher) and kernels.cached_signatures(dispatcher)


def test_the_continuous_proof_needs_no_closed_loop_kernel():
    assert set(kernels.mission_kernels(0.0)) < set(ALL)
    assert "geoauv.core.loop:fly" not in kernels.mission_kernels(0.0)


WORK = """
import sys
from geoauv.cli import main
from geoauv import kernels
from numba.core.dispatcher import Dispatcher
kernels.start(kernels.mission_kernels({rate}))
dispatched = []  # every call numba had to type, load or compile for (none expected)
original = Dispatcher._compile_for_args
def counted(self, *args, **kws):
    dispatched.append(self.py_func.__qualname__)
    return original(self, *args, **kws)
Dispatcher._compile_for_args = counted
kernels.start = lambda names: 0.0  # the command's own start-up: done above
assert main(["--quiet", "mission", "run", "mission3", "--rate", "{rate}", "--control",
             "{control}", "--no-figures", "--json", "--out", sys.argv[1]]) == 0
print("DISPATCHED", dispatched)
"""


@pytest.mark.parametrize(("rate", "control"), [(0, "open"), (20, "lqr")])
def test_after_the_start_up_the_work_loads_no_kernel(tmp_path, rate, control):
    """In a fresh process: the start-up, then `mission run mission3`; no kernel dispatch
    falls back to numba's typing/loading path (Dispatcher._compile_for_args) any more."""
    proc = subprocess.run([sys.executable, "-c", WORK.format(rate=rate, control=control),
                           str(tmp_path / "m3")], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[-1] == "DISPATCHED []", proc.stdout[-2000:]


def test_caches_older_than_any_core_source_are_dropped(tmp_path, monkeypatch) -> None:
    """A kernel compiles in what it calls from other modules, which numba's own check of the
    kernel's file does not see: any core source newer than a cache drops every core cache."""
    import os

    from geoauv.core import drop_stale_caches

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    (tmp_path / "laws.py").write_text("x = 1\n")
    (tmp_path / "loop.py").write_text("y = 2\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    files = [cache / "loop.fly-262.py311.nbi", cache / "loop.fly-262.py311.1.nbc"]
    for path in files:
        path.write_bytes(b"")
    for path in (*files, tmp_path / "loop.py"):
        os.utime(path, (1000.0, 1000.0))
    os.utime(tmp_path / "laws.py", (999.0, 999.0))
    assert drop_stale_caches(tmp_path) == 0 and all(p.exists() for p in files)  # all fresh
    os.utime(tmp_path / "laws.py", (1001.0, 1001.0))  # laws.py edited after the loop's cache
    assert drop_stale_caches(tmp_path) == 2 and not any(p.exists() for p in files)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))  # the user's own cache: untouched
    files[0].write_bytes(b"")
    os.utime(files[0], (1000.0, 1000.0))
    assert drop_stale_caches(tmp_path) == 0 and files[0].exists()
