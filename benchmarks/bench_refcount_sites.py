"""The reference counts of one compiled flight of mission 3, function by function.

Run: ``PYTHONPATH=src python benchmarks/bench_refcount_sites.py [--control lqr|pd|open]
[--feedback onboard|truth] [--imu gyro1|imu3] [--sites N]`` (needs gdb; about a minute at
a million counts). :mod:`bench_refcounts` gives a flight's total; this says where they are
made. The flight runs under gdb with a breakpoint on numba's ``NRT_incref``; at each hit the
return address (the top of the stack: the function is a leaf) is tallied, and the addresses
are named from the symbols of ``loop.fly``'s compiled object (``nm``; its callees are linked
into it). Each compiled function's count is printed, largest first, then the ``N`` busiest
call sites (function + offset): a function whose array arguments are counted at each call
shows one site per array, all with the same count (issue 25: an array held in a function
with a branch to an error return, or bound by an inlined call in a loop, counts; one read
and used in a straight line does not).
"""

from __future__ import annotations

import argparse
import bisect
import collections
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

_ENV = "GEOAUV_REFCOUNT_SITES"  # the scratch folder the two sides share (set by main)
_CHILD = "GEOAUV_REFCOUNT_SITES_FLIGHT"  # the flight gdb runs: control|feedback|imu


def _child(control: str, feedback: str, imu: str, folder: Path) -> None:
    """A warm-up flight, the symbols and NRT_incref's address written, a trap for gdb to
    set its breakpoint, the flight counted, a trap to end."""
    from numba.core import codegen
    from numba.core.runtime import nrt

    keep = codegen.CPUCodeLibrary._set_compiled_object

    def kept(library, value):  # the object loaded from the cache, kept for its symbols
        library.geoauv_object = value
        return keep(library, value)

    codegen.CPUCodeLibrary._set_compiled_object = kept
    sys.path.insert(0, str(Path(__file__).parent))
    from bench_onboard_kernels import fresh

    from geoauv import Vehicle
    from geoauv.control.flight import FlightSettings, Tracker, fly
    from geoauv.core import loop
    from geoauv.runner import plan_mission_ref

    planned, truth = plan_mission_ref("mission3"), Vehicle.load("lauv")
    settings = FlightSettings(control=control, feedback=feedback, imu=imu)
    calls, original = [], loop.fly

    def spy(*args):
        calls.append(args)
        return original(*args)

    loop.fly = spy
    try:
        fly(planned, truth, settings, Tracker(planned, settings))
    finally:
        loop.fly = original
    args = fresh(calls[0])
    with open(folder / "symbols", "w") as out:
        for result in loop.fly.overloads.values():
            library = result.library
            obj = getattr(library, "geoauv_object", None) or library._compiled_object
            (folder / "fly.o").write_bytes(obj)
            listing = subprocess.run(["nm", "-S", "--defined-only", str(folder / "fly.o")],
                                     capture_output=True, text=True, check=True).stdout
            for line in listing.splitlines():
                parts = line.split()
                if len(parts) == 4 and parts[2] in "tTWw":
                    address = library._codegen._engine.get_function_address(parts[3])
                    if address:
                        out.write(f"{address:x} {parts[1]} {parts[3]}\n")
    incref = nrt.rtsys.library.get_pointer_to_function("NRT_incref")
    (folder / "incref").write_text(f"{incref:x}\n")
    os.kill(os.getpid(), signal.SIGTRAP)
    loop.fly(*args)
    os.kill(os.getpid(), signal.SIGTRAP)


def _gdb_side(folder: Path, sites: int) -> None:
    """Run the child to its first trap, count NRT_incref's callers to the second, print."""
    import gdb  # noqa: PLC0415 (only inside gdb)

    returns = collections.Counter()

    class Incref(gdb.Breakpoint):
        def stop(self):
            sp = int(gdb.parse_and_eval("$sp"))
            memory = gdb.selected_inferior().read_memory(sp, 8).tobytes()
            returns[int.from_bytes(memory, "little")] += 1
            return False

    gdb.execute("set pagination off")
    gdb.execute("handle SIGTRAP stop nopass")
    gdb.execute("run")
    point = Incref(f"*0x{(folder / 'incref').read_text().strip()}", internal=True)
    gdb.execute("continue")
    point.delete()
    symbols = sorted((int(a, 16), int(s, 16), n) for a, s, n in
                     (line.split() for line in open(folder / "symbols")))
    starts = [s[0] for s in symbols]
    by_function, by_site = collections.Counter(), collections.Counter()
    for address, count in returns.items():
        i = bisect.bisect_right(starts, address) - 1
        if i >= 0 and address < starts[i] + symbols[i][1]:
            name, offset = _short(symbols[i][2]), address - starts[i]
        else:
            name, offset = "(outside loop.fly's object)", 0
        by_function[name] += count
        by_site[(name, offset)] += count
    print(f"increfs in one flight: {sum(returns.values()):,}")
    for name, count in by_function.most_common():
        print(f"{count:10,}  {name}")
    print(f"\nthe {sites} busiest call sites (function + byte offset of the return)")
    for (name, offset), count in by_site.most_common(sites):
        print(f"{count:10,}  {name} +{offset:#x}")
    gdb.execute("kill")


def _short(mangled: str) -> str:
    """geoauv.core.loop._command from numba's mangled _ZN6geoauv4core4loop8_commandB4v..."""
    if not mangled.startswith("_ZN"):
        return mangled
    rest, names = mangled[3:], []
    while rest and rest[0].isdigit():
        digits = len(rest) - len(rest.lstrip("0123456789"))
        size = int(rest[:digits])
        names.append(rest[digits:digits + size])
        rest = rest[digits + size:]
    return ".".join(names) or mangled


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--control", default="lqr", choices=("lqr", "pd", "open"))
    parser.add_argument("--feedback", default="onboard", choices=("onboard", "truth"))
    parser.add_argument("--imu", default="gyro1", choices=("gyro1", "imu3"))
    parser.add_argument("--sites", type=int, default=30)
    options = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        env = dict(os.environ, **{_ENV: f"{folder}|{options.sites}",
                                  _CHILD: f"{options.control}|{options.feedback}|{options.imu}"})
        child = [sys.executable, __file__]
        run = subprocess.run(["gdb", "-batch", "-x", __file__, "--args", *child], env=env,
                             capture_output=True, text=True)
        table = run.stdout[run.stdout.find("increfs in one flight"):]
        if not table.startswith("increfs"):
            sys.exit(f"bench_refcount_sites: gdb did not count the flight:\n{run.stderr[-2000:]}")
        print(f"{options.control}, {options.feedback} feedback ({options.imu}), mission 3")
        print(table.split("Kill the program")[0].split("[Inferior")[0].rstrip())


if __name__ == "__main__":
    if os.environ.get(_ENV) and "gdb" in sys.modules:
        shared, count = os.environ[_ENV].split("|")
        _gdb_side(Path(shared), int(count))
    elif os.environ.get(_CHILD):  # the flight gdb runs (control|feedback|imu)
        _child(*os.environ[_CHILD].split("|"), Path(os.environ[_ENV].split("|")[0]))
    else:
        main()
