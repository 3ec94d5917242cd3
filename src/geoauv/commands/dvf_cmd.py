"""``geoauv dvf``: decoupling vector fields of an actuation scenario, and checks of one field."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from geoauv.commands.args import (
    add_vehicle_argument,
    emit_json,
    number,
    parse_floats,
    parse_indices,
)
from geoauv.errors import InputError, attributed
from geoauv.options import MOTION_NAMES
from geoauv.ranges import Range

if TYPE_CHECKING:  # numpy, the vehicle and the decoupling modules (scipy, sympy): by the runs
    from geoauv.decoupling import Inputs
    from geoauv.vehicle import Vehicle


CHECK_TOL = 1e-9  # dvf check's relative tolerance (geoauv.decoupling.check_field's default)


def _common(kept: bool = False) -> argparse.ArgumentParser:
    """The scenario options of ``dvf`` and ``dvf check``; ``kept``: check's, without defaults
    of their own, so that those given before ``check`` (``dvf --actuated 1,2 check``) are
    kept, not replaced by check's defaults."""
    common = argparse.ArgumentParser(add_help=False)
    add_vehicle_argument(common)
    which = common.add_mutually_exclusive_group()
    which.add_argument("--actuated", metavar="LIST",
                       help="pure-motion inputs by index, e.g. 1,3,4,5,6 (1-3 surge, sway, "
                       "heave; 4-6 roll, pitch, yaw)")
    which.add_argument("--thrusters", action="store_true",
                       help="the input distribution of the vehicle's thrusters (G^-1 T)")
    which.add_argument("--failed-thrusters", metavar="LIST",
                       help="the thrusters that remain when these (1-based) have failed")
    common.add_argument("--tol", type=number(Range("", 1e-15, 1e-2)),
                        help=f"dvf check: relative tolerance of the span and decoupling tests "
                        f"(default {CHECK_TOL:g})")
    common.add_argument("--json", action="store_true", help="print JSON")
    if kept:
        for action in common._actions:
            action.default = argparse.SUPPRESS
    return common


def register(sub: argparse._SubParsersAction) -> None:
    common = _common()
    p = sub.add_parser(
        "dvf", parents=[common], help="decoupling vector fields of an actuation scenario",
        description="Decoupling vector fields (thesis section 3, Proposition 2): the constant "
        "fields V = sum c_i X_i with V and nabla~_V V in the span of the inputs, so that "
        "their integral curves can be flown from rest to rest (in both directions). Lists the "
        "families the set decomposes into (linear subspaces, quadric cones, ...): symbolically "
        "for pure-motion inputs, numerically for the vehicle. Without a scenario: the LAUV's "
        "--actuated 1,3,4,5,6.",
        epilog="examples: geoauv dvf --actuated 1,3,4,5,6 | geoauv dvf --failed-thrusters 5 | "
        "geoauv dvf --catalogue | geoauv dvf check --actuated 1,3,4,5,6 --xi 1,0,0,0,0.1,0",
    )
    p.add_argument("--catalogue", action="store_true",
                   help="all 63 pure-motion scenarios with their families (Markdown; --json)")
    p.set_defaults(run=run_families)
    dsub = p.add_subparsers(dest="dvf_command", metavar="check")
    check = dsub.add_parser(
        "check", parents=[_common(kept=True)], help="is one field decoupling?",
        description="Check one constant field V = sum xi_i X_i: in the span of the inputs or "
        "not, decoupling or not (nabla~_V V in the span), and the residual, the G-norm of the "
        "component of nabla~_V V outside the span. Prints in_span, decoupling, residual "
        "(with --json as one object).")
    check.add_argument("--xi", required=True, metavar="x1,...,x6",
                       help="coefficients in X1..X6: body velocity nu1..3 (m/s), Omega1..3 "
                       "(rad/s)")

    check.set_defaults(run=run_check)


def scenario(args: argparse.Namespace, vehicle: Vehicle) -> Inputs:
    """The input distribution the arguments name (default: the LAUV's pure inputs)."""
    from geoauv.decoupling import pure_inputs, thruster_inputs

    given = _scenario_options(args)
    if len(given) > 1:  # one before `check`, one after: the group cannot see both
        raise InputError(f"{' '.join(given)}: expected one of --actuated, --thrusters, "
                         "--failed-thrusters")
    if args.thrusters:
        return thruster_inputs(vehicle)
    if args.failed_thrusters is not None:
        failed = parse_indices(args.failed_thrusters, "--failed-thrusters",
                               len(vehicle.thrusters))
        with attributed(f"--failed-thrusters {args.failed_thrusters}"):
            return thruster_inputs(vehicle, failed)
    actuated = (parse_indices(args.actuated, "--actuated", 6) if args.actuated is not None
                else [1, 3, 4, 5, 6])
    with attributed(f"--actuated {args.actuated}"):
        return pure_inputs(actuated, vehicle.metric, vehicle.drag)


def _scenario_options(args: argparse.Namespace) -> list[str]:
    """The scenario options given, as typed."""
    return [text for text, given in (
        (f"--actuated {args.actuated}", args.actuated is not None),
        ("--thrusters", args.thrusters),
        (f"--failed-thrusters {args.failed_thrusters}", args.failed_thrusters is not None))
        if given]


def _symbolic(inputs: Inputs, vehicle: Vehicle) -> list[dict] | None:
    from geoauv.decoupling_symbolic import H, symbolic_families

    if inputs.pure is None or not vehicle.is_diagonal:
        return None
    return [{"kind": f.kind, "dimension": f.dimension, "equations": f.equations(),
             "equations_h": f.equations(H)} for f in symbolic_families(inputs.pure)]


def run_families(args: argparse.Namespace) -> int:
    if args.tol is not None:
        raise InputError(f"--tol {args.tol:g} without check: expected dvf check (--tol is "
                         "the tolerance of check's span and decoupling tests)")
    if args.catalogue:
        return run_catalogue(args)
    import numpy as np

    from geoauv.decoupling import describe, families
    from geoauv.vehicle import Vehicle

    vehicle = Vehicle.load(args.vehicle)
    inputs = scenario(args, vehicle)
    numeric = [describe(f) for f in families(inputs)]
    symbolic = _symbolic(inputs, vehicle)
    if args.json:
        emit_json({"vehicle": vehicle.name, "inputs": inputs.label, "rank": inputs.rank,
                   "symbolic_families": symbolic, "families": numeric})
        return 0
    names = (", ".join(MOTION_NAMES[i - 1] for i in inputs.pure) if inputs.pure else
             f"rank {inputs.rank}")
    print(f"decoupling vector fields V = sum c_i X_i for inputs {inputs.label} ({names}), "
          f"vehicle {vehicle.name}")
    if symbolic:
        print("  symbolic (generic m1..m3, j1..j3; V = sum h_i I_i^-1 with h_i = G_ii c_i):")
        for k, f in enumerate(symbolic, start=1):
            print(f"   {k}. {f['kind']}, dimension {f['dimension']}: "
                  f"{'; '.join(f['equations'])}   [h: {'; '.join(f['equations_h'])}]")
    print(f"  for {vehicle.name}:")
    for k, f in enumerate(numeric, start=1):
        dim = f["dimension"] if f["dimension"] is not None else "?"
        print(f"   {k}. {f['kind']}, dimension {dim}: {'; '.join(f['equations'])}")
        print(f"      example V = {np.round(f['example'], 4).tolist()}")
    return 0


def run_check(args: argparse.Namespace) -> int:
    from geoauv.decoupling import check_field
    from geoauv.vehicle import Vehicle

    if args.catalogue:
        raise InputError("--catalogue with check: expected one or the other (check tests one "
                         "field of one scenario)")
    vehicle = Vehicle.load(args.vehicle)
    inputs = scenario(args, vehicle)
    xi = parse_floats(args.xi, 6, "--xi", Range("m and rad", -1e4, 1e4))
    with attributed(f"--xi {args.xi}"):
        result = check_field(inputs, xi, tol=CHECK_TOL if args.tol is None else args.tol)
    out = {"vehicle": vehicle.name, "inputs": inputs.label, **result.as_dict()}
    if args.json:
        emit_json(out)
        return 0
    print(f"V = {args.xi} for inputs {inputs.label}: in span {result.in_span}, decoupling "
          f"{result.decoupling} (reverse {result.reverse_decoupling}), residual "
          f"{result.residual:.3g} (relative {result.relative_residual:.3g})")
    return 0


def catalogue_rows(vehicle: Vehicle) -> list[dict]:
    """One row per non-empty subset of the six pure motions (symbolic and for the vehicle),
    with a progress bar over the 63 scenarios."""
    from geoauv.decoupling import describe, families, pure_inputs
    from geoauv.decoupling_symbolic import H, scenarios, symbolic_families
    from geoauv.progress import bar

    rows = []
    every = scenarios()
    with bar(len(every), "dvf --catalogue", unit="scenario") as progress:
        for actuated in every:
            numeric = families(pure_inputs(actuated, vehicle.metric, vehicle.drag))
            rows.append({
                "actuated": list(actuated),
                "motions": [MOTION_NAMES[i - 1] for i in actuated],
                "families": [{"kind": f.kind, "dimension": f.dimension,
                              "equations": f.equations(), "equations_h": f.equations(H)}
                             for f in symbolic_families(actuated)],
                "vehicle_families": [describe(f) | {"example": None} for f in numeric],
            })
            progress.update(1)
    return rows


def run_catalogue(args: argparse.Namespace) -> int:
    from geoauv.vehicle import Vehicle

    if given := _scenario_options(args):
        raise InputError(f"--catalogue with {' '.join(given)}: expected no scenario (the "
                         "catalogue lists all 63 pure-motion scenarios)")
    vehicle = Vehicle.load(args.vehicle)
    rows = catalogue_rows(vehicle)
    if args.json:
        emit_json({"vehicle": vehicle.name, "scenarios": rows})
        return 0
    print(catalogue_markdown(rows, vehicle.name))
    return 0


def catalogue_markdown(rows: list[dict], vehicle: str) -> str:
    lines = [
        "# Decoupling vector fields of every pure-motion actuation scenario",
        "",
        "Generated by `geoauv dvf --catalogue` (do not edit by hand). V = sum c_i X_i; each "
        "family is given by its equations for generic parameters (m1..m3, j1..j3 distinct, no "
        f"coincidences); the last column is the decomposition for the vehicle `{vehicle}`, "
        "which differs where the real components of an intersection of quadrics depend on the "
        "signs of the parameters.",
        "",
        "| # | actuated | motions | families (generic) | for " + vehicle + " |",
        "|---|---|---|---|---|",
    ]
    for k, row in enumerate(rows, start=1):
        fams = "<br>".join(f"{f['kind']} (dim {f['dimension']}): {'; '.join(f['equations'])}"
                           for f in row["families"])
        veh = "<br>".join(f"{f['kind']} (dim {f['dimension']}): {'; '.join(f['equations'])}"
                          for f in row["vehicle_families"])
        lines.append(f"| {k} | {','.join(map(str, row['actuated']))} | "
                     f"{' + '.join(row['motions'])} | {fams} | {veh} |")
    return "\n".join(lines)
