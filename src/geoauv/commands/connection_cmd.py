"""``geoauv connection``: the table of covariant derivatives (thesis Table 2), computed."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from geoauv.commands.args import add_vehicle_argument, emit_json
from geoauv.errors import InputError

if TYPE_CHECKING:  # numpy, sympy (1-2 s to import) and the vehicle: imported by the run
    import numpy as np
    import sympy as sp

    from geoauv.vehicle import Vehicle


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "connection", help="print the table of covariant derivatives (thesis Table 2)",
        description="Print every covariant derivative nabla~_{X_i} X_j of the drag-modified "
        "Levi-Civita connection of the vehicle's kinetic-energy metric (thesis Table 2), "
        "computed from G by the Koszul formula: coefficients in the standard basis X1..X6 "
        "(X1..X3 surge, sway, heave; X4..X6 roll, pitch, yaw), with the formula in m1..j3, "
        "D1..D6 for a diagonal metric. Diagonal entries carry the drag term +D_i/G_ii X_i, "
        "valid for a positive velocity component (it is D_i |v_i| v_i / G_ii in general).",
    )
    add_vehicle_argument(p)
    p.add_argument("--basis", choices=("standard", "input"), default="standard",
                   help="standard: nabla_{X_i} X_j; input: nabla_{I_i} I_j with I_i = G# pi_i "
                   "(coefficients still in X1..X6)")
    p.add_argument("--symbolic", action="store_true",
                   help="include the symbolic formulas in --json (diagonal metrics only; the "
                   "text shows them for a diagonal metric with or without it)")
    p.add_argument("--no-drag", action="store_true",
                   help="the Levi-Civita connection itself, without the drag term")
    p.add_argument("--json", action="store_true",
                   help='print {"entries": [{"i", "j", "coefficients": [c1..c6]}, ...]}')
    p.set_defaults(run=run)


def numeric_table(vehicle: Vehicle, basis: str, drag: bool) -> np.ndarray:
    """[i, j, :] = coefficients in X1..X6 of nabla~ of the chosen basis fields."""
    import numpy as np

    from geoauv.connection import christoffel, input_basis_table

    gamma = christoffel(vehicle.metric) if basis == "standard" else input_basis_table(
        vehicle.metric)
    if drag:
        g_inv = np.linalg.inv(vehicle.metric)
        fields = np.eye(6) if basis == "standard" else g_inv
        for i in range(6):
            # drag term of the field F_i at unit positive speed: G^-1 D (F_i * |F_i|)
            gamma[i, i] += g_inv @ (vehicle.drag * fields[:, i] * np.abs(fields[:, i]))
    return np.where(np.abs(gamma) < 1e-15, 0.0, gamma)


def symbolic_entries(basis: str, drag: bool) -> list[list[sp.Matrix]]:
    """Formulas of the same table in m1..j3 (and D1..D6), for a diagonal metric.

    In the input basis I_i = X_i / G_ii every entry, drag included, is the standard one
    divided by G_ii G_jj (the connection is bilinear over constants).
    """
    import sympy as sp

    from geoauv.connection import METRIC_SYMBOLS, symbolic_christoffel, symbolic_modified_table

    table = symbolic_modified_table() if drag else symbolic_christoffel()
    if basis == "input":
        g = METRIC_SYMBOLS
        table = [[(table[i][j] / (g[i] * g[j])).applyfunc(sp.factor) for j in range(6)]
                 for i in range(6)]
    return table


def _formula(vec: sp.Matrix) -> str:
    import sympy as sp

    terms = [f"({sp.factor(v)}) X{k + 1}" for k, v in enumerate(vec) if v != 0]
    return " + ".join(terms) if terms else "0"


def run(args: argparse.Namespace) -> int:
    from geoauv.vehicle import Vehicle

    vehicle = Vehicle.load(args.vehicle)
    if args.symbolic and not vehicle.is_diagonal:
        raise InputError(f"--symbolic: vehicle {vehicle.name} has a full (non-diagonal) metric;"
                         " formulas are given for diagonal metrics only")
    drag = not args.no_drag
    table = numeric_table(vehicle, args.basis, drag)
    formulas = symbolic_entries(args.basis, drag) if vehicle.is_diagonal else None
    name = "nabla" if args.no_drag else "nabla~"
    fields = ("X", "X") if args.basis == "standard" else ("I", "I")
    entries = []
    for i in range(6):
        for j in range(6):
            entry = {"i": i + 1, "j": j + 1, "coefficients": table[i, j].tolist()}
            if args.symbolic:
                entry["symbolic"] = _formula(formulas[i][j])
            entries.append(entry)
    if args.json:
        emit_json({"vehicle": vehicle.name, "connection": name, "basis": args.basis,
                   "drag_convention": None if args.no_drag else
                   "diagonal entries at unit positive speed; D_i |v_i| v_i in general",
                   "entries": entries})
        return 0
    print(f"{name}_{{{fields[0]}_i}} {fields[1]}_j for {vehicle.name} "
          f"(coefficients in X1..X6; X1-3 surge/sway/heave, X4-6 roll/pitch/yaw)")
    for e in entries:
        i, j = e["i"], e["j"]
        values = " + ".join(f"{v:.6g} X{k + 1}" for k, v in enumerate(e["coefficients"]) if v)
        text = f"  ({i},{j})  {values or '0'}"
        if formulas is not None:
            text += f"    = {_formula(formulas[i - 1][j - 1])}"
        print(text)
    return 0
