"""``geoauv simulate``: integrate the full dynamics from a pose under given thrusts."""

from __future__ import annotations

import argparse
import csv
import io
import math
import time
from typing import TYPE_CHECKING

from geoauv.commands.args import (
    add_out_argument,
    add_vehicle_argument,
    emit_json,
    number,
    parse_floats,
    parse_pose,
)
from geoauv.errors import InputError, attributed
from geoauv.jsontext import write_json
from geoauv.output import OutputFolder
from geoauv.ranges import DURATION_S, MAX_SAMPLES, RTOL, SAMPLE_RATE_HZ, SPEED, Range

if TYPE_CHECKING:  # numpy and the vehicle are imported by the run, not for --help
    import numpy as np

    from geoauv.vehicle import Vehicle

DEFAULT_OUT = "runs/simulate"

TABLE_TIME_S = Range("s", 0.0, 1e5)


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
    p.add_argument("--start", default="0,0,1,0,0,0", metavar="x,y,z,roll,pitch,yaw",
                   help="start pose: metres and degrees (zyx Euler; z down, not above the "
                   "surface); default 0,0,1,0,0,0: 1 m deep")
    p.add_argument("--velocity", default="0,0,0,0,0,0", metavar="nu1,nu2,nu3,om1,om2,om3",
                   help="start body velocity: m/s and rad/s (default 0)")
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument("--thrust", metavar="u1,...,un",
                       help="constant thruster forces in N, in the vehicle file's order")
    group.add_argument("--thrust-table", metavar="CSV",
                       help="CSV with header t,u_1,...,u_n (s, N); linear in between, "
                       "held at the ends")
    p.add_argument("--duration", type=number(DURATION_S), required=True,
                   help=f"simulated time in s ({DURATION_S.expected()})")
    p.add_argument("--rtol", type=number(RTOL), default=1e-9,
                   help=f"relative tolerance (default 1e-9; {RTOL.expected()})")
    p.add_argument("--sample-rate", type=number(SAMPLE_RATE_HZ), default=10.0,
                   help=f"output samples per second (default 10; {SAMPLE_RATE_HZ.expected()})")
    p.add_argument("--through-surface", dest="stop_at_surface", action="store_false",
                   help="do not stop at the surface (depth z = 0): go on as if there were "
                   "water above it (the model has no free surface); by default the run ends "
                   "when the centre of gravity reaches the surface, and says so")
    p.add_argument("--plot", action="store_true",
                   help="also draw DIR/pose.png and DIR/velocity.png")
    add_out_argument(p, DEFAULT_OUT)
    p.add_argument("--json", action="store_true", help="print summary.json on stdout")
    p.set_defaults(run=run)


def read_thrust_table(path: str, count: int, limits: list[Range] | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and thrust rows (N) of a CSV with header t,u_1..u_count.

    Errors name the file's own line numbers (blank lines are skipped but counted); the times
    must increase strictly from 0 or later, and thrust k must lie inside ``limits[k]``.
    """
    expected = ["t"] + [f"u_{k}" for k in range(1, count + 1)]
    from geoauv.readers import MAX_CSV_BYTES, read_text

    text = read_text(path, MAX_CSV_BYTES, "CSV thrust table", InputError)
    try:
        return _read_rows(csv.reader(io.StringIO(text, newline="")), path, expected, limits)
    except csv.Error as exc:
        raise InputError(f"{path}: not a CSV text file ({exc}): expected a thrust table"
                         ) from None


def _read_rows(reader, path: str, expected: list[str], limits: list[Range] | None
               ) -> tuple[np.ndarray, np.ndarray]:
    import numpy as np

    header = next((row for row in reader if row), None)  # blank lines before it are skipped
    if header is None or [c.strip() for c in header] != expected:
        got = ",".join(header) if header is not None else "an empty file"
        raise InputError(f"{path}: line {max(reader.line_num, 1)}: header is '{got}': "
                         f"expected '{','.join(expected)}'")
    data: list[list[float]] = []
    for row in reader:
        if not row:
            continue
        where = f"{path}: line {reader.line_num}"
        if len(row) != len(expected):
            raise InputError(f"{where}: '{','.join(row)}': expected {len(expected)} "
                             f"comma-separated numbers ({','.join(expected)})")
        values = [_cell(name, text, where) for name, text in zip(expected, row, strict=True)]
        if not TABLE_TIME_S.ok(values[0]) or (data and values[0] <= data[-1][0]):
            raise InputError(f"{where}: t = {values[0]:g}: expected times that increase "
                             f"strictly, each {TABLE_TIME_S.expected()}")
        _check_thrusts(values[1:], limits, f"{where}: u")
        data.append(values)
        if len(data) > MAX_SAMPLES:
            raise InputError(f"{where}: more than {MAX_SAMPLES} rows: expected a shorter table")
    if len(data) < 2:
        raise InputError(f"{path}: {len(data)} data line(s): expected at least two")
    table = np.array(data)
    return table[:, 0], table[:, 1:]


def _cell(name: str, text: str, where: str) -> float:
    """One finite number of a thrust table; the error names the line and the column."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        unit = "s" if name == "t" else "N"
        raise InputError(f"{where}: {name} = {text.strip()!r}: expected a finite number "
                         f"({unit})")
    return value


def thruster_ranges(vehicle: Vehicle) -> list[Range]:
    """Each thruster's force range (N) from its motor's limits."""
    return [Range(f"N, {t.name}", t.motor.min_thrust, t.motor.max_thrust)
            for t in vehicle.thrusters]


def _check_thrusts(values: list[float], limits: list[Range] | None, what: str) -> None:
    for k, (value, rng) in enumerate(zip(values, limits or [], strict=False), start=1):
        if not rng.ok(value):
            raise InputError(f"{what}_{k} = {value:g}: expected {rng.expected()}")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from geoauv.progress import stages
    from geoauv.simulate import Start, check_run, relative, simulate
    from geoauv.vehicle import Vehicle

    if args.out is None:  # '' is refused by the output folder, not replaced
        args.out = DEFAULT_OUT
    output = OutputFolder(args.out)  # checked now, written only when the run succeeded
    vehicle = Vehicle.load(args.vehicle)
    start = parse_pose(args.start, "--start")
    velocity = parse_floats(args.velocity, 6, "--velocity", SPEED)
    with attributed(f"--duration {args.duration:g} --sample-rate {args.sample_rate:g}"):
        check_run(args.duration, args.rtol, args.sample_rate)
    n, limits = len(vehicle.thrusters), thruster_ranges(vehicle)
    if args.thrust is not None:
        thrust = np.array(parse_floats(args.thrust, n, "--thrust"))
        _check_thrusts(list(thrust), limits, f"--thrust {args.thrust}: u")
    else:
        thrust = read_thrust_table(args.thrust_table, n, limits)
    with stages("simulate", ("simulating", "writing")) as stage:
        stage("simulating")
        clock = time.perf_counter()
        result = simulate(vehicle, thrust, args.duration,
                          Start(start[:3], np.radians(start[3:]), velocity),
                          relative(args.rtol), args.sample_rate,
                          stop_at_surface=args.stop_at_surface)
        wall = time.perf_counter() - clock
        stage("writing")
        with output as folder:
            summary = _write(args, vehicle, start, velocity, result, wall, folder)
    if args.json:
        emit_json(summary | {"folder": str(args.out)})
        return 0
    final = result.final_pose()
    surfaced = (f"; reached the surface at t = {result.t[-1]:.6g} s and stopped there "
                "(--through-surface to go on)" if result.surfaced else "")
    print(f"simulated {result.t[-1]:.6g} s of {vehicle.name} in {wall:.3f} s: final position "
          f"{np.round(final['position'], 4).tolist()} m, attitude "
          f"{np.round(final['euler_deg'], 3).tolist()} deg{surfaced}; wrote "
          f"{args.out}/trajectory.csv" + (", pose.png, velocity.png" if args.plot else ""))
    return 0


def _write(args: argparse.Namespace, vehicle: Vehicle, start: list[float],
           velocity: list[float], result, wall: float, folder) -> dict:
    result.write_csv(folder / "trajectory.csv")
    summary = {
        "vehicle": vehicle.name,
        "duration_s": args.duration,
        "rtol": args.rtol,
        "start": {"position": start[:3], "euler_deg": start[3:], "body_velocity": velocity},
        "final": {**result.final_pose(),
                  "body_velocity": result.body_velocity[-1].tolist()},
        "end_time_s": float(result.t[-1]),
        "surfaced": result.surfaced,
        "stop_at_surface": args.stop_at_surface,
        "samples": int(result.t.size),
        "wall_time_s": wall,
    }
    write_json(folder / "summary.json", summary)
    if args.plot:
        from geoauv.plots import plot_pose, plot_velocity

        label = f"{vehicle.name}: start {start} (m, deg)"
        plot_pose(result, folder / "pose.png", f"Pose — {label}")
        plot_velocity(result, folder / "velocity.png", f"Body velocity — {label}")
    return summary
