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
