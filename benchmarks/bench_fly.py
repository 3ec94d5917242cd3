"""`mission fly` over TCP to `vehicle-sim`, idle and beside CPU-bound processes (issue 23).

For each condition (idle; ``--busy N`` processes running ``while 1: pass``, started and
killed here) and each mission, RUNS flights: a fresh ``geoauv vehicle-sim`` at the mission's
start pose, ``geoauv mission fly MISSION --control lqr`` over TCP, then its summary.json:
the final depth and attitude error (from the virtual vehicle's truth) and the command timing
(how late each 20 Hz command was written to the link, against its deadline). Prints one line
per flight and a table: flights within 5 cm of depth and 3 deg of attitude at the end, and
the timing p50/p99 over all commands of the condition.

    .venv/bin/python benchmarks/bench_fly.py [--runs 5] [--idle-runs 2] [--busy 2]
        [--missions mission1,mission3]

The machine is shared: other work running at the same time adds to the load (the figures
say what was measured, not what an idle machine gives).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

GEOAUV = str(Path(sys.executable).with_name("geoauv"))
DEPTH_M, ATTITUDE_DEG = 0.05, 3.0  # the "end within" figures


def start_pose(mission: str) -> str:
    from geoauv import se3
    from geoauv.runner import plan_mission_ref

    pose = plan_mission_ref(mission, None).plan.pose(0.0)
    euler = np.degrees(se3.matrix_to_euler(pose[:3, :3]))
    return ",".join(f"{v:.6g}" for v in (*pose[:3, 3], *euler))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_listening(port: int, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 0.2):
            return
        time.sleep(0.1)
    raise RuntimeError(f"vehicle-sim did not listen on {port}")


def fly_once(mission: str, pose: str, out: Path) -> dict:
    port = free_port()
    sim = subprocess.Popen([GEOAUV, "vehicle-sim", "--listen", f"127.0.0.1:{port}",
                            "--start", pose], stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    try:
        wait_listening(port)
        done = subprocess.run([GEOAUV, "mission", "fly", mission, "--control", "lqr",
                               "--link", f"tcp://127.0.0.1:{port}", "--http", "127.0.0.1:0",
                               "--out", str(out)], capture_output=True, text=True,
                              timeout=600)
    finally:
        sim.terminate()
        sim.wait(10)
    if done.returncode != 0:
        return {"error": (done.stderr or done.stdout).strip().splitlines()[-1:]}
    return json.loads((out / "summary.json").read_text())


def busy(n: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", "while 1: pass"]) for _ in range(n)]


def condition(name: str, missions: list[str], runs: int, workers: int) -> dict:
    procs = busy(workers)
    rows, late = [], []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for mission in missions:
                pose = start_pose(mission)
                for k in range(runs):
                    s = fly_once(mission, pose, Path(tmp) / f"{mission}-{k}")
                    if "error" in s:
                        print(f"{name:7s} {mission} run {k + 1}: FAILED {s['error']}",
                              flush=True)
                        rows.append((mission, None, None, False))
                        continue
                    fe = s["final_error"]
                    ok = fe["depth_m"] <= DEPTH_M and fe["attitude_deg"] <= ATTITUDE_DEG
                    timing = s["command_timing"]["written"]
                    print(f"{name:7s} {mission} run {k + 1}: final depth {fe['depth_m']:.3f} m, "
                          f"attitude {fe['attitude_deg']:.2f} deg {'ok' if ok else 'OUT'}; "
                          f"commands written late p50 {timing['p50_ms']:.1f} / p99 "
                          f"{timing['p99_ms']:.1f} / max {timing['max_ms']:.1f} ms, "
                          f"{s['command_timing']['skipped_steps']} skipped"
                          f"{'; ' + s['stopped_why'] if s.get('stopped_why') else ''}",
                          flush=True)
                    rows.append((mission, fe["depth_m"], fe["attitude_deg"], ok))
                    late.append((timing["p50_ms"], timing["p99_ms"]))
    finally:
        for p in procs:
            p.kill()
            p.wait()
    return {"rows": rows, "late": late}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5, help="loaded flights per mission")
    ap.add_argument("--idle-runs", type=int, default=2, help="idle flights per mission")
    ap.add_argument("--busy", type=int, default=2, help="CPU-bound processes beside it")
    ap.add_argument("--missions", default="mission1,mission3")
    args = ap.parse_args()
    missions = args.missions.split(",")
    print(f"load before: {os.getloadavg()[0]:.1f} (1 min average; the machine is shared)")
    results = {"idle": condition("idle", missions, args.idle_runs, 0),
               "loaded": condition("loaded", missions, args.runs, args.busy)}
    print(f"\n| condition | mission | within {DEPTH_M * 100:g} cm, {ATTITUDE_DEG:g} deg | "
          "worst depth (m) | worst attitude (deg) |")
    print("|---|---|---|---|---|")
    for name, res in results.items():
        for mission in missions:
            rows = [r for r in res["rows"] if r[0] == mission]
            good = [r for r in rows if r[1] is not None]
            worst_d = max((r[1] for r in good), default=float("nan"))
            worst_a = max((r[2] for r in good), default=float("nan"))
            print(f"| {name} | {mission} | {sum(r[3] for r in rows)} of {len(rows)} | "
                  f"{worst_d:.3f} | {worst_a:.2f} |")
    for name, res in results.items():
        if res["late"]:
            p50 = np.median([v[0] for v in res["late"]])
            p99 = max(v[1] for v in res["late"])
            print(f"command timing {name}: written late p50 {p50:.1f} ms (median of the "
                  f"flights), p99 {p99:.1f} ms (worst flight)")
    print(f"load after: {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
