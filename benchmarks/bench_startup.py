"""Start-up of the command: `geoauv --help`, `geoauv --version` and the `--help` of every
sub-command, nested ones included (`geoauv mission run --help`), median of 5 runs each; then
`geoauv mission run mission3 --rate 0 --control open`'s reported times.

Run: ``.venv/bin/python benchmarks/bench_startup.py [--repeats N] [--skip-help]``. Prints the
wall time of each (a fresh process each run, as a user types it), its CPU time (user + system,
less sensitive to a loaded machine) and, independent of the load, which of the heavy packages
(numpy, numba, scipy, sympy, matplotlib, toppra, casadi, aiohttp, asyncio, dask) each
imported: none should (the target, on an idle 2-core machine, is <= 0.5 s wall). Python's
bytecode cache is used as a user's install has it (PYTHONDONTWRITEBYTECODE is dropped from
the commands' environment; the first, untimed run writes it). For mission
3's continuous proof: the medians of the start-up (numba and its cached kernels,
geoauv.kernels), planning and flight times the command reports (--json), and of planning +
flight (the target: <= 0.2 s).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time

# The commands' environment: Python's default, the bytecode of geoauv's modules cached.
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
HEAVY = ("numpy", "numba", "scipy", "sympy", "matplotlib", "toppra", "casadi", "aiohttp",
         "asyncio", "dask")


def commands() -> list[list[str]]:
    """``--version``, then ``COMMAND --help`` of every command the parser holds."""
    from geoauv.cli import build_parser, command_paths

    return [["--version"]] + [[*words, "--help"] for words in command_paths(build_parser())]


def heavy_imports(command: list[str]) -> list[str]:
    """The heavy top-level packages `python -X importtime -m geoauv COMMAND` imports."""
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "geoauv", *command],
                          capture_output=True, text=True, check=True, env=ENV)
    names = {line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines()}
    return [h for h in HEAVY if h in names]


def wall_time(command: list[str], repeats: int) -> tuple[float, float]:
    """Median wall time and median CPU time (user + system, less sensitive to a loaded
    machine) of `python -m geoauv COMMAND` over ``repeats`` fresh processes."""
    times, cpus = [], []
    for _ in range(repeats):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "geoauv", *command],
                       capture_output=True, check=True, env=ENV)
        times.append(time.perf_counter() - start)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return statistics.median(times), statistics.median(cpus)


MISSION_RUN = ["mission", "run", "mission3", "--rate", "0", "--control", "open",
               "--no-figures", "--json"]


def mission_run_times(repeats: int) -> dict[str, float]:
    """Medians over ``repeats`` fresh processes of the start-up, planning and flight times
    (s) `mission run mission3 --rate 0 --control open --json` reports, and of their sum."""
    import json
    import tempfile

    runs = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as folder:
            proc = subprocess.run([sys.executable, "-m", "geoauv", "--quiet", *MISSION_RUN,
                                   "--out", f"{folder}/m3"], capture_output=True, text=True,
                                  check=True, env=ENV)
        data = json.loads(proc.stdout)
        runs.append({"startup_s": data["startup_s"], "planning_s": data["planning_s"],
                     "flight_s": data["flight_s"],
                     "planning + flight": data["planning_s"] + data["flight_s"]})
    return {key: statistics.median(r[key] for r in runs) for key in runs[0]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--skip-help", action="store_true", help="only the mission run times")
    args = parser.parse_args()
    load = os.getloadavg()[0]
    print(f"geoauv --version and SUB --help, median of {args.repeats} fresh processes (1-minute "
          f"load {load:.1f} on {os.cpu_count()} cores)")
    walls = []
    for command in [] if args.skip_help else commands():
        heavy = heavy_imports(command)
        wall, cpu = wall_time(command, args.repeats)
        walls.append(wall)
        print(f"  geoauv {' '.join(command):<32} {wall:6.3f} s wall, {cpu:6.3f} s "
              f"CPU   heavy imports: {', '.join(heavy) or 'none'}")
    if walls:
        print(f"  slowest {max(walls):.3f} s wall of {len(walls)} commands (1-minute load now "
              f"{os.getloadavg()[0]:.1f})")
    times = mission_run_times(args.repeats)
    print(f"geoauv {' '.join(MISSION_RUN)}, median of {args.repeats} fresh processes (1-minute "
          f"load now {os.getloadavg()[0]:.1f}):")
    print("  " + ", ".join(f"{key} {value:.3f} s" for key, value in times.items()))


if __name__ == "__main__":
    main()
