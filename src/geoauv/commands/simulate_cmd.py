"""``geoauv simulate``: integrate the full dynamics from a pose under given thrusts."""

from __future__ import annotations

import argparse
import csv
import json
import time

import numpy as np

from geoauv.cli import add_vehicle_argument, out_dir, parse_floats
from geoauv.errors import InputError
from geoauv.simulate import simulate
from geoauv.vehicle import Vehicle


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate", help="simulate the full 6-DOF dynamics under thruster forces",
        description="Integrate the full 6-DOF dynamics (Fossen form, eq. 2.2: added mass, "
        "Coriolis, quadratic drag, gravity and buoyancy) from a start pose and body velocity "
        "under constant thruster forces or a thrust table, with an adaptive 8th-order method. "
        "Writes DIR/trajectory.csv (t, x, y, z, phi, theta, psi, nu_1..3, omega_1..3; metres, "
        "radians zyx, body velocities) and DIR/summary.json. Inertial axes: z points down.",
        epilog="example: geoauv simulate --start 0,0,1,0,20,0 --thrust 0,0,0,0,0,0 "
        "--duration 30 --out runs/rise",
    )
    add_vehicle_argument(p)
    p.add_argument("--start", default="0,0,0,0,0,0", metavar="x,y,z,roll,pitch,yaw",
                   help="start pose: metres and degrees (zyx Euler); default at rest at origin")
    p.add_argument("--velocity", default="0,0,0,0,0,0", metavar="nu1,nu2,nu3,om1,om2,om3",
                   help="start body velocity: m/s and rad/s (default 0)")
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument("--thrust", metavar="u1,...,un",
                       help="constant thruster forces in N, in the vehicle file's order")
    group.add_argument("--thrust-table", metavar="CSV",
                       help="CSV with header t,u_1,...,u_n (s, N); linear in between, "
                       "held at the ends")
    p.add_argument("--duration", type=float, required=True, help="simulated time in s")
    p.add_argument("--rtol", type=float, default=1e-9, help="relative tolerance (default 1e-9)")
    p.add_argument("--sample-rate", type=float, default=10.0,
                   help="output samples per second (default 10)")
    p.add_argument("--stop-at-surface", action="store_true",
                   help="end the run when the vehicle reaches the surface (depth z = 0)")
    p.add_argument("--plot", action="store_true",
                   help="also draw DIR/pose.png and DIR/velocity.png")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.set_defaults(run=run)


def read_thrust_table(path: str, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and thrust rows (N) of a CSV with header t,u_1..u_count."""
    expected = ["t"] + [f"u_{k}" for k in range(1, count + 1)]
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            rows = list(csv.reader(handle))
    except OSError as exc:
        raise InputError(f"{path}: cannot read thrust table: {exc.strerror}") from None
    if not rows or [c.strip() for c in rows[0]] != expected:
        got = ",".join(rows[0]) if rows else "an empty file"
        raise InputError(f"{path}: header is '{got}': expected '{','.join(expected)}'")
    data = []
    for line, row in enumerate(rows[1:], start=2):
        try:
            values = [float(v) for v in row]
        except ValueError:
            raise InputError(f"{path}: line {line}: '{','.join(row)}': expected numbers") from None
        if len(values) != count + 1 or not all(np.isfinite(values)):
            raise InputError(f"{path}: line {line}: expected {count + 1} finite numbers")
        data.append(values)
    table = np.array(data).reshape(-1, count + 1)
    if len(table) < 2 or np.any(np.diff(table[:, 0]) <= 0):
        raise InputError(f"{path}: column t: expected at least two strictly increasing times")
    return table[:, 0], table[:, 1:]


def run(args: argparse.Namespace) -> int:
    vehicle = Vehicle.load(args.vehicle)
    start = parse_floats(args.start, 6, "--start")
    velocity = parse_floats(args.velocity, 6, "--velocity")
    n = len(vehicle.thrusters)
    if args.thrust is not None:
        thrust = np.array(parse_floats(args.thrust, n, "--thrust"))
    else:
        thrust = read_thrust_table(args.thrust_table, n)
    folder = out_dir(args.out)
    clock = time.perf_counter()
    result = simulate(vehicle, thrust, args.duration, start[:3], np.radians(start[3:]),
                      velocity, rtol=args.rtol, sample_rate=args.sample_rate,
                      stop_at_surface=args.stop_at_surface)
    wall = time.perf_counter() - clock
    result.write_csv(folder / "trajectory.csv")
    summary = {
        "vehicle": vehicle.name,
        "duration_s": args.duration,
        "rtol": args.rtol,
        "start": {"position": start[:3], "euler_deg": start[3:], "body_velocity": velocity},
        "final": {**result.final_pose(),
                  "body_velocity": result.body_velocity[-1].tolist()},
        "end_time_s": float(result.t[-1]),
        "surfaced": bool(args.stop_at_surface and result.t[-1] < args.duration),
        "samples": int(result.t.size),
        "wall_time_s": wall,
    }
    (folder / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if args.plot:
        from geoauv.plots import plot_pose, plot_velocity

        label = f"{vehicle.name}: start {start} (m, deg)"
        plot_pose(result, folder / "pose.png", f"Pose — {label}")
        plot_velocity(result, folder / "velocity.png", f"Body velocity — {label}")
    final = summary["final"]
    print(f"simulated {result.t[-1]:.6g} s of {vehicle.name} in {wall:.3f} s: final position "
          f"{np.round(final['position'], 4).tolist()} m, attitude "
          f"{np.round(final['euler_deg'], 3).tolist()} deg; wrote {folder}/trajectory.csv"
          + (", pose.png, velocity.png" if args.plot else ""))
    return 0
