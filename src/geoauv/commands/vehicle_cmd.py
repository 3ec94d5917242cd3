"""``geoauv vehicle show``: parameters and derived quantities of a vehicle."""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING

from geoauv.commands.args import emit_json
from geoauv.tomlread import shipped_names

if TYPE_CHECKING:  # numpy and the vehicle are imported by the runs, not for --help
    import numpy as np

    from geoauv.vehicle import Vehicle


def register(sub: argparse._SubParsersAction) -> None:
    vehicle = sub.add_parser("vehicle", help="inspect vehicle files",
                             description="Inspect vehicle files (shipped: "
                             + ", ".join(shipped_names("vehicles")) + "; `geoauv vehicle list`).")
    vsub = vehicle.add_subparsers(dest="vehicle_command", required=True, metavar="ACTION")
    lst = vsub.add_parser("list", help="list the shipped vehicles and where their files are",
                          description="List the shipped vehicle files: name, description, "
                          "mass, B - W and the file each is read from.")
    lst.add_argument("--json", action="store_true", help="print JSON")
    lst.set_defaults(run=run_list)
    show = vsub.add_parser(
        "show", help="print a vehicle's parameters and derived quantities",
        description="Print a vehicle's parameters (thesis Table 4) and derived quantities: "
        "net buoyancy B-W, the metric G, the thruster matrix T (rows surge, sway, heave, roll, "
        "pitch, yaw) and its rank, the thrust envelope (largest pure force or moment per "
        "body axis within the thrust limits) and the terminal speeds the damping gives at "
        "those forces (and at any --at AXIS=FORCE).",
    )
    show.add_argument("vehicle", nargs="?", default="lauv", metavar="NAME|FILE",
                      help="shipped vehicle name or path to a vehicle TOML file (default: lauv)")
    show.add_argument("--json", action="store_true", help="print one JSON object instead")
    show.add_argument("--at", action="append", default=[], metavar="AXIS=FORCE",
                      help="also the terminal speed under this steady force (N, or N m for "
                      "roll, pitch, yaw) on one axis alone, e.g. --at surge=85; repeatable")
    show.set_defaults(run=run_show)


def run_list(args: argparse.Namespace) -> int:
    from geoauv.vehicle import Vehicle, available_vehicles

    rows = []
    for name in available_vehicles():
        v = Vehicle.load(name)
        rows.append({"name": name, "description": v.description, "mass_kg": v.mass,
                     "net_buoyancy_N": v.net_buoyancy, "file": v.path})
    if args.json:
        emit_json({"vehicles": rows})
        return 0
    for r in rows:
        print(f"{r['name']:<14} {r['mass_kg']:g} kg, B - W = {r['net_buoyancy_N']:.3f} N: "
              f"{r['description']}\n{'':<14} {r['file']}")
    return 0


def vehicle_summary(vehicle: Vehicle) -> dict:
    """Everything `vehicle show --json` prints, as plain Python data."""
    import numpy as np

    from geoauv.allocation import AXES, AXIS_UNITS, axis_envelope

    tm = vehicle.thruster_matrix
    envelope = axis_envelope(vehicle)
    return {
        "name": vehicle.name,
        "description": vehicle.description,
        "source": vehicle.source,
        "file": vehicle.path,
        "mass_kg": vehicle.mass,
        "weight_N": vehicle.weight,
        "buoyancy_N": vehicle.buoyancy,
        "net_buoyancy_N": vehicle.net_buoyancy,
        "center_of_gravity_m": list(vehicle.center_of_gravity),
        "center_of_buoyancy_m": list(vehicle.center_of_buoyancy),
        "dimensions_m": list(vehicle.dimensions),
        "metric": vehicle.metric.tolist(),
        "drag": vehicle.drag.tolist(),
        "linear_drag": vehicle.linear_drag.tolist(),
        "thruster_matrix": tm.tolist(),
        "thruster_matrix_rank": int(np.linalg.matrix_rank(tm)),
        "thrusters": [
            {"name": t.name, "motor": t.motor.name, "port": t.port,
             "position_m": list(t.position), "direction": list(t.direction),
             "min_thrust_N": t.motor.min_thrust, "max_thrust_N": t.motor.max_thrust,
             "limits_are_estimates": t.motor.estimate, "curve_voltage_V": t.motor.voltage}
            for t in vehicle.thrusters
        ],
        "thrust_envelope": {
            axis: {"min": float(envelope[k, 0]), "max": float(envelope[k, 1]),
                   "unit": AXIS_UNITS[k]}
            for k, axis in enumerate(AXES)
        },
        "terminal_speed": {
            axis: {"at_max": vehicle.terminal_speed(k, float(envelope[k, 1])),
                   "at_min": vehicle.terminal_speed(k, float(envelope[k, 0])),
                   "unit": SPEED_UNITS[k]}
            for k, axis in enumerate(AXES)
        },
    }


SPEED_UNITS = ("m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")


def _forces_at(vehicle: Vehicle, items: list[str]) -> list[dict]:
    """The --at AXIS=FORCE requests, each with its terminal speed; bad text: InputError."""
    from geoauv.allocation import AXES
    from geoauv.errors import InputError

    out = []
    for item in items:
        axis, _, value = item.partition("=")
        try:
            force = float(value)
        except ValueError:
            force = float("nan")
        if axis not in AXES or not math.isfinite(force):
            raise InputError(f"--at {item!r}: expected AXIS=FORCE with AXIS one of "
                             f"{', '.join(AXES)} and FORCE a finite number (N or N m)")
        k = AXES.index(axis)
        out.append({"axis": axis, "force": force,
                    "terminal_speed": vehicle.terminal_speed(k, force), "unit": SPEED_UNITS[k]})
    return out


def _matrix_lines(matrix: np.ndarray, rows: tuple[str, ...] | None = None) -> list[str]:
    lines = []
    for k, row in enumerate(matrix):
        label = f"{rows[k]:>6} " if rows else "  "
        lines.append(label + " ".join(f"{v:9.4f}" for v in row))
    return lines


def run_show(args: argparse.Namespace) -> int:
    from geoauv.vehicle import Vehicle

    vehicle = Vehicle.load(args.vehicle)
    info = vehicle_summary(vehicle)
    info["terminal_speed_at"] = _forces_at(vehicle, args.at)
    if args.json:
        emit_json(info)
        return 0
    lines = [
        f"vehicle {vehicle.name}: {vehicle.description}",
        f"  file {vehicle.path}",
        f"  source: {vehicle.source}",
        f"  mass {vehicle.mass} kg, weight W {vehicle.weight} N, buoyancy B {vehicle.buoyancy} N",
        f"  net buoyancy B - W = {vehicle.net_buoyancy:.4f} N"
        + (" (positively buoyant: floats up)" if vehicle.net_buoyancy > 0 else ""),
        f"  centre of gravity {list(vehicle.center_of_gravity)} m, "
        f"centre of buoyancy {list(vehicle.center_of_buoyancy)} m (body axes)",
        f"  dimensions {list(vehicle.dimensions)} m",
        "  metric G (rigid body + added mass; kg, kg m^2):",
        *_matrix_lines(vehicle.metric),
        f"  drag D (kg/m x3, kg m^2 x3): {vehicle.drag.tolist()}",
        f"  linear damping L (kg/s x3, kg m^2/s x3): {vehicle.linear_drag.tolist()}",
        "  thrusters (position m, direction, limits N):",
    ]
    for k, t in enumerate(info["thrusters"], start=1):
        est = " (estimated)" if t["limits_are_estimates"] else ""
        lines.append(f"    u{k} {t['name']:<26} {t['motor']:<4} port {t['port']:<6} "
                     f"r={t['position_m']} d={t['direction']} "
                     f"[{t['min_thrust_N']}, {t['max_thrust_N']}]{est}")
    lines.append(f"  thruster matrix T (6 x {len(vehicle.thrusters)}), "
                 f"rank {info['thruster_matrix_rank']}:")
    lines += _matrix_lines(vehicle.thruster_matrix, tuple(info["thrust_envelope"]))
    lines.append("  thrust envelope (pure force/moment per axis within the limits):")
    for axis, e in info["thrust_envelope"].items():
        lines.append(f"    {axis:<6} {e['min']:8.4f} .. {e['max']:8.4f} {e['unit']}")
    lines.append("  terminal speed at those forces (D v^2 + L v = F on one axis):")
    for axis, v in info["terminal_speed"].items():
        lines.append(f"    {axis:<6} {v['at_min']:8.4f} .. {v['at_max']:8.4f} {v['unit']}")
    for r in info["terminal_speed_at"]:
        lines.append(f"  terminal {r['axis']} speed at {r['force']:g}: "
                     f"{r['terminal_speed']:.4f} {r['unit']}")
    print("\n".join(lines))
    return 0
