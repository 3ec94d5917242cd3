"""How fast and how small the refusals of hostile inputs are (issue 24): the figures the tests
only bound loosely.

Run: ``PYTHONPATH=$PWD/src .venv/bin/python benchmarks/bench_hostile.py``

Each case runs ``geoauv`` in a fresh child process (``python -m geoauv ...``), so its peak
memory is the child's own (``ru_maxrss``); the figures printed are the wall time of the
command and its peak memory above that of the same command on a good input (the imports and
the interpreter). Cases: compression bombs (zstd declaring 200 MiB, zstd and lz4 lying about
their size) through ``log export``; a 100 MiB TOML file through ``vehicle show`` and as
``mission fly --identified`` (refused before the link is tried); a Dask
"scheduler" that accepts and never speaks, through ``robust --dask`` (1 s timeout); a stiff
vehicle through ``simulate`` (the step-size collapse). The machine is shared: wall times are
noisy; the memory figures are not.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.test_hostile_recordings import _bombs, mcap_file, telemetry  # noqa: E402


def child(argv: list[str], cwd: Path) -> tuple[int, float, float, str]:
    """(exit code, wall s, peak MiB, stderr) of ``geoauv argv`` in a fresh process."""
    code = ("import resource, sys, runpy; sys.argv = ['geoauv', *sys.argv[1:]]\n"
            "try:\n    runpy.run_module('geoauv', run_name='__main__')\n"
            "except SystemExit as e:\n    code = e.code\n"
            "sys.stderr.write('MAXRSS %d\\n' % resource.getrusage(resource.RUSAGE_SELF)"
            ".ru_maxrss)\nsys.exit(code)")
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", code, *argv], cwd=cwd, capture_output=True,
                          text=True, env={**os.environ, "PYTHONPATH": str(ROOT / "src")},
                          timeout=600)
    wall = time.perf_counter() - start
    lines = done.stderr.strip().splitlines()
    rss = int(lines[-1].split()[1]) / 1024 if lines and lines[-1].startswith("MAXRSS") else 0
    return done.returncode, wall, rss, "\n".join(lines[:-1])


def main() -> None:
    with tempfile.TemporaryDirectory() as folder:
        here = Path(folder)
        good = mcap_file(here / "good.mcap", telemetry(40))
        _, base_wall, base_rss, _ = child(["log", "export", str(good), "--out", "g"], here)
        print(f"baseline: log export of a good 40-message recording: {base_wall:.2f} s, "
              f"{base_rss:.0f} MiB peak")
        print("| case | exit | wall s | peak MiB above baseline | line |")
        print("|---|---|---|---|---|")
        for kind, log in _bombs(here).items():
            report(kind, child(["log", "export", str(log), "--out", "o"], here), base_rss)
            print(f"|   the refusal itself (read_log in this process) | | "
                  f"{refusal_time(log):.3f} | | |")
        big = here / "big.toml"
        with big.open("wb") as handle:
            handle.write(b"#" + b"x" * (100 * 2**20) + b"\n")
        _, v_wall, v_rss, _ = child(["vehicle", "show", "lauv"], here)
        report("100 MiB TOML (vehicle show)", child(["vehicle", "show", str(big)], here), v_rss)
        print(f"|   the refusal itself (read_toml in this process) | | {toml_time(big):.3f} | | |")
        report("100 MiB TOML (mission fly --identified, before the link)", child(
            ["mission", "fly", "mission1", "--identified", str(big), "--link",
             "tcp://127.0.0.1:1", "--http", "127.0.0.1:0", "--out", "f"], here), v_rss)
        with silent_server() as address:
            report("silent Dask scheduler (--dask-timeout 1)", child(
                ["robust", "mission1", "--samples", "1", "--uncertainty",
                 str(ROOT / "vehicles" / "lauv-uncertainty.toml"), "--dask", address,
                 "--dask-timeout", "1", "--out", "r"], here), v_rss)
        stiff = stiff_vehicle(here / "stiff.toml")
        report("stiff vehicle (simulate 10 s)", child(
            ["simulate", "--vehicle", str(stiff), "--thrust", "0.1,0,0,0,0.1,0", "--duration",
             "10", "--out", "s"], here), v_rss)
        report("LAUV, same simulate (for comparison)", child(
            ["simulate", "--thrust", "0.1,0,0,0,0.1,0", "--duration", "10", "--out", "s2"],
            here), v_rss)


def refusal_time(log: Path) -> float:
    """Seconds from opening ``log`` to its refusal (imports done)."""
    from geoauv.errors import InputError
    from geoauv.station.recording import read_log

    start = time.perf_counter()
    try:
        list(read_log(log))
    except InputError:
        pass
    return time.perf_counter() - start


def toml_time(path: Path) -> float:
    """Seconds to refuse the TOML file ``path`` (imports done)."""
    from geoauv.errors import VehicleFileError
    from geoauv.readers import read_toml

    start = time.perf_counter()
    try:
        read_toml(path, VehicleFileError)
    except VehicleFileError:
        pass
    return time.perf_counter() - start


def report(case: str, result: tuple[int, float, float, str], base: float) -> None:
    code, wall, rss, err = result
    line = err.splitlines()[-1][:110] if err else ""
    print(f"| {case} | {code} | {wall:.2f} | {max(0.0, rss - base):.0f} | {line} |")


class silent_server:
    """A TCP server that accepts and never answers (a context manager giving its address)."""

    def __enter__(self) -> str:
        self.server = socket.socket()
        self.server.bind(("127.0.0.1", 0))
        self.server.listen(8)
        self.server.settimeout(0.2)
        self.stop, self.accepted = threading.Event(), []
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()
        return f"tcp://127.0.0.1:{self.server.getsockname()[1]}"

    def _serve(self) -> None:
        while not self.stop.is_set():
            try:
                self.accepted.append(self.server.accept()[0])
            except OSError:
                pass

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join()
        for conn in self.accepted:
            conn.close()
        self.server.close()


def stiff_vehicle(path: Path) -> Path:
    """The LAUV with a roll inertia of 1e-7 kg m^2 against a roll drag of 1e8 (allowed
    values, condition 2.3e7): a time constant of 1e-15 s."""
    text = (ROOT / "src" / "geoauv" / "vehicles" / "lauv.toml").read_text()
    text = text.replace("rotational_kg_m2 = [0.0153, 0.2213, 0.0178]",
                        "rotational_kg_m2 = [1e-7, 0.2213, 0.0178]", 1)
    text = text.replace("rotational_kg_m2 = [4.0, 4.0, 8.0]", "rotational_kg_m2 = [1e8, 1e8, 1e8]",
                        1)
    path.write_text(text)
    return path


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()
    main()
