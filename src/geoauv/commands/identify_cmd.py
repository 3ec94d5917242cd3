"""``geoauv identify``: drag, added mass and mass properties from experiments -> vehicle file."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from geoauv.commands.args import emit_json, number, vehicle_ref
from geoauv.errors import GeoauvError, InputError, attributed
from geoauv.output import OutputFile, OutputFolder
from geoauv.ranges import Range

if TYPE_CHECKING:  # numpy, the vehicle and the identification modules (scipy): by the runs
    from geoauv.identify.decay import DecayExperiment

METRIC_NAMES = ("m1", "m2", "m3", "j1", "j2", "j3")
DOCS = "Experiments, file formats and assumptions: docs/identification.md."


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("identify", help="estimate drag, added mass and mass properties from "
                       "experiments and write a vehicle file",
                       description="Thesis Appendix B and section 4.2: estimate a vehicle's "
                       "parameters with their uncertainties. " + DOCS)
    isub = p.add_subparsers(dest="identify_command", required=True, metavar="ACTION")
    tow = isub.add_parser("drag-tow", help="D1..D3 from the falling-weight experiment",
                          description="Translational drag D_i and C_D per axis from falling-"
                          "weight trials (drop height, fall time, scale tensions, weight), "
                          "with the spread over trials. " + DOCS)
    tow.add_argument("file", metavar="FILE", help="drag-tow experiment (TOML)")
    tow.add_argument("--model", choices=("accelerating", "steady"),
                     help="override the file's model: accelerating (fall from rest, needs "
                     "the axis inertia) or steady (the thesis's: speed = height / time)")
    tow.add_argument("--friction", type=number(Range("N", 0.0, 1e6)), metavar="N",
                     help="pulley friction to subtract (N), overrides the file")
    tow.add_argument("--vehicle", type=vehicle_ref, metavar="NAME|FILE",
                     help="vehicle whose metric gives the axis inertias m_i (trimmed neutral) "
                     "where the file has no inertia_kg")
    tow.add_argument("--plot", metavar="PNG", help="write a figure of force against speed")
    tow.add_argument("--drop", action="append", default=[], metavar="AXIS:N",
                     help="leave out trial N (from 1, in file order) of an axis, e.g. surge:3 "
                     "(repeat for more)")
    _add_accept(tow)
    tow.add_argument("--json", action="store_true", help="print JSON instead of text")
    tow.set_defaults(run=run_tow)
    dec = isub.add_parser("decay", help="D4..D6 from free-decay gyro records",
                          description="Fit D4, D5, D6 (and optionally the centre of buoyancy's "
                          "z) by least squares between the simulated and the measured angular "
                          "velocity of roll/pitch releases and yaw spin-downs. " + DOCS)
    dec.add_argument("file", metavar="FILE", nargs="?",
                     help="decay experiment (TOML, with CSV records); with --from-log, "
                     "optional: its [experiment] settings and model vehicle, records replaced")
    dec.add_argument("--from-log", metavar="SESSION.mcap",
                     help="cut yaw spin-down records out of a station recording instead")
    dec.add_argument("--window", action="append", default=[], metavar="T0,T1",
                     help="with --from-log: one release per window, s since the recording's "
                     "first message (repeat for more)")
    dec.add_argument("--vehicle", type=vehicle_ref, metavar="NAME|FILE",
                     help="with --from-log and no FILE: the model vehicle (trimmed neutral)")
    dec.add_argument("--plot", metavar="PNG", help="write measured against fitted rates")
    _add_accept(dec)
    dec.add_argument("--json", action="store_true", help="print JSON instead of text")
    dec.set_defaults(run=run_decay)
    am = isub.add_parser("added-mass", help="mass properties and strip-theory added mass",
                         description="Weight, displaced volume, centres of gravity and "
                         "buoyancy, B - W, rigid-body inertia and strip-theory added masses "
                         "(m1..m3, j1..j3) from a component list. " + DOCS)
    am.add_argument("file", metavar="FILE", help="component file (TOML)")
    am.add_argument("--compare", type=vehicle_ref, metavar="NAME|FILE",
                    help="compare the metric with a vehicle file's (e.g. lauv: thesis Table 4)")
    am.add_argument("--method", choices=("strip", "panel"), default="strip",
                    help="added mass by strip theory (default) or by the 3-D panel method "
                    "(Capytaine, unbounded fluid: deep submergence)")
    am.add_argument("--mesh", metavar="MESH",
                    help="hull surface mesh for --method panel (STL, GDF, ... in the "
                    "component file's frame, m) instead of the meshed wetted components")
    am.add_argument("--json", action="store_true", help="print JSON instead of text")
    am.set_defaults(run=run_added_mass)
    veh = isub.add_parser("vehicle", help="run a whole identification project -> vehicle file",
                          description="Components, drag tow and decay in order, each feeding "
                          "the next; writes a vehicle file that the rest of geoauv loads, "
                          "every estimated value with its uncertainty as a comment. " + DOCS,
                          epilog="example: geoauv identify vehicle "
                          "examples/identify/lauv-project.toml --out runs/lauv-identified.toml")
    veh.add_argument("file", metavar="FILE", help="identification project (TOML)")
    veh.add_argument("--out", required=True, metavar="VEHICLE.toml", help="vehicle file to write")
    veh.add_argument("--figures", metavar="DIR", help="also write tow.png and decay.png here")
    veh.add_argument("--drop", action="append", default=[], metavar="AXIS:N",
                     help="leave out a tow trial, e.g. surge:3 (repeat for more)")
    _add_accept(veh)
    veh.set_defaults(run=run_vehicle)
    syn = isub.add_parser("synthesize", help="write synthetic experiments from a known vehicle",
                          description="Generate the synthetic example experiments (clearly "
                          "labelled) from the LAUV reconstruction with known drag, with "
                          "realistic noise, to try the fits on. " + DOCS)
    syn.add_argument("--components", default="examples/identify/lauv-components.toml",
                     metavar="FILE", help="component file of the truth vehicle")
    syn.add_argument("--seed", type=number(Range("", 0, 2**32 - 1, whole=True)), default=1,
                     help="noise seed, a whole number from 0 to 2^32 - 1 (default 1)")
    syn.add_argument("--out", required=True, metavar="DIR", help="output folder")
    syn.set_defaults(run=run_synthesize)


def _add_accept(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--accept", action="store_true",
                        help="report (and write) the result even if a self-check fails, marked "
                        "as accepted despite the failed checks (otherwise exit code 1)")


def checks_verdict(checks, accept: bool) -> int:
    """Failed checks on stderr, one line each with the numbers; exit code 1 unless accepted."""
    from geoauv.identify.checks import failures

    failed = failures(checks)
    if not failed:
        return 0
    for check in failed:
        sys.stderr.write(f"geoauv: check failed: {check.subject}: {check.name}: "
                         f"{check.detail}\n")
    if accept:
        sys.stderr.write(f"geoauv: {len(failed)} failed check(s) ACCEPTED (--accept)\n")
        return 0
    sys.stderr.write(f"geoauv: {len(failed)} check(s) failed: the result is not trustworthy "
                     "(fix the data, --drop a trial, or --accept to keep it)\n")
    return 1


def _print_checks(checks) -> None:
    from geoauv.identify.checks import PASS, verdict

    print(f"  self-checks: {verdict(checks)}")
    for check in checks:
        if check.status != PASS:
            print(f"    {check.line()}")


def run_tow(args: argparse.Namespace) -> int:
    import numpy as np

    from geoauv.identify.checks import failures
    from geoauv.identify.decay import ballasted
    from geoauv.identify.project import with_axis_inertia
    from geoauv.identify.tow import analyse, load_tow, parse_drops
    from geoauv.progress import stages
    from geoauv.vehicle import Vehicle

    plot = OutputFile(args.plot, "--plot") if args.plot else None  # checked before the work
    with stages("identify drag-tow", ("reading", "fitting", "drawing")) as stage:
        stage("reading")
        exp = load_tow(args.file)
        if args.model:
            exp = replace(exp, model=args.model)
        if args.friction is not None:
            exp = replace(exp, friction=args.friction)
        if args.vehicle:
            exp = with_axis_inertia(exp, ballasted(Vehicle.load(args.vehicle)))
        stage("fitting")
        results = analyse(exp, parse_drops(args.drop, exp))
        if plot:
            from geoauv.identify.figures import plot_tow

            stage("drawing")
            with plot as png:
                plot_tow(results, png, accepted=args.accept)
    checks = [c for r in results for c in r.checks]
    if args.json:
        emit_json({"file": exp.file, "model": exp.model, "synthetic": exp.synthetic,
                   "axes": [{"axis": r.axis, "D_kg_per_m": r.drag, "sigma": r.sigma,
                             "interval95": list(r.interval), "C_D": r.drag_coefficient,
                             "C_D_interval95": list(r.drag_coefficient_interval),
                             "trials": {"speed_m_s": r.speed.tolist(),
                                        "force_N": r.force.tolist(),
                                        "D_kg_per_m": r.coefficient.tolist(),
                                        "tension_ratio": r.tension_check.tolist(),
                                        "used": list(r.labels)},
                             "checks": [c.as_json() for c in r.checks]}
                            for r in results],
                   "passed": not failures(checks), "accepted": bool(args.accept)})
        return checks_verdict(checks, args.accept)
    label = " (SYNTHETIC data)" if exp.synthetic else ""
    print(f"drag tow {exp.file}{label}: model {exp.model}, drop {exp.height} m, "
          f"pulley friction {exp.friction} N")
    for r in results:
        print(f"  {r.axis:<6} D = {r.drag:.4g} kg/m +- {r.sigma:.2g} (1 sigma, "
              f"{r.coefficient.size} trials), 95 % [{r.interval[0]:.4g}, {r.interval[1]:.4g}]; "
              f"C_D = {r.drag_coefficient:.3g} [{r.drag_coefficient_interval[0]:.3g}, "
              f"{r.drag_coefficient_interval[1]:.3g}] (log scale)")
        off = np.abs(r.tension_check - 1.0)
        if off.size and off.max() > 0.1:
            k = int(np.argmax(off))
            print(f"         note: trial {r.labels[k]}: mean tension is "
                  f"{r.tension_check[k]:.2f} x what the {exp.model} model predicts (friction? "
                  "unsteady fall?)")
    _print_checks(checks)
    return checks_verdict(checks, args.accept)


def _decay_experiment(args: argparse.Namespace) -> DecayExperiment:
    """The decay file, or the records cut from --from-log with its or --vehicle's model."""
    from geoauv.identify.decay import DecayExperiment, load_decay
    from geoauv.vehicle import Vehicle

    if not args.from_log:
        if args.window or args.vehicle:
            raise InputError("--window and --vehicle need --from-log SESSION.mcap")
        if not args.file:
            raise InputError("FILE: a decay experiment file is needed (or --from-log)")
        return load_decay(args.file)
    from geoauv.identify.fromlog import parse_window, records_from_log

    if not args.window:
        raise InputError(f"--from-log {args.from_log}: needs one or more --window T0,T1")
    records = records_from_log(args.from_log, [parse_window(w) for w in args.window])
    if args.file:
        return replace(load_decay(args.file, Vehicle.load(args.vehicle) if args.vehicle
                                  else None), records=records, file=args.from_log)
    if not args.vehicle:
        raise InputError(f"--from-log {args.from_log}: needs --vehicle (the model) or FILE")
    return DecayExperiment(file=args.from_log, vehicle=Vehicle.load(args.vehicle),
                           neutral_ballast=True, fit_buoyancy_offset=False, fit_gyro_bias=True,
                           synthetic=False, description="", records=records)


def run_decay(args: argparse.Namespace) -> int:
    import numpy as np

    from geoauv.identify.checks import failures
    from geoauv.identify.decay import fit_decay
    from geoauv.progress import stages

    plot = OutputFile(args.plot, "--plot") if args.plot else None  # checked before the work
    with stages("identify decay", ("reading", "fitting", "drawing")) as stage:
        stage("reading")
        exp = _decay_experiment(args)
        stage("fitting")
        fit = fit_decay(exp)
        if plot:
            from geoauv.identify.figures import plot_decay

            stage("drawing")
            with plot as png:
                plot_decay(fit, png, accepted=args.accept)
    rows = [{"name": n, "value": float(v), "sigma": float(s), "interval95": list(map(float, i))}
            for n, v, s, i in zip(fit.names, fit.values, fit.sigma, fit.interval, strict=True)]
    if args.json:
        emit_json({"file": exp.file, "synthetic": exp.synthetic, "parameters": rows,
                   "residual_rms_deg_s": float(np.degrees(fit.residual_rms)),
                   "start": fit.start, "checks": [c.as_json() for c in fit.checks],
                   "passed": not failures(fit.checks), "accepted": bool(args.accept)})
        return checks_verdict(fit.checks, args.accept)
    label = " (SYNTHETIC data)" if exp.synthetic else ""
    print(f"free decay {exp.file}{label}: {len(exp.records)} record(s), model vehicle "
          f"{exp.vehicle.name}{', trimmed neutral' if exp.neutral_ballast else ''}")
    for row in rows:
        unit = _decay_unit(row["name"])
        print(f"  {row['name']:<9} = {row['value']:.5g} {unit} +- {row['sigma']:.2g} "
              f"(1 sigma), 95 % [{row['interval95'][0]:.5g}, {row['interval95'][1]:.5g}]")
    print(f"  residual rms {np.degrees(fit.residual_rms):.3f} deg/s; start: {fit.start}")
    _print_checks(fit.checks)
    return checks_verdict(fit.checks, args.accept)


def _decay_unit(name: str) -> str:
    if name.startswith("D"):
        return "kg m^2"
    return "m" if name == "z_B" else "rad/s"


def run_added_mass(args: argparse.Namespace) -> int:
    import numpy as np

    from geoauv.identify.components import load_components
    from geoauv.identify.estimate import estimate
    from geoauv.identify.project import format_vector
    from geoauv.progress import stages
    from geoauv.vehicle import Vehicle

    parts, fluid = load_components(args.file)
    other = Vehicle.load(args.compare) if args.compare else None  # checked before the work
    if args.mesh and args.method != "panel":
        raise InputError(f"--mesh {args.mesh}: needs --method panel")
    mesh = None
    if args.mesh:
        from geoauv.identify.panel import load_hull_mesh

        with attributed("--mesh"):
            mesh = load_hull_mesh(args.mesh)
    names = ("nominal added mass", "Monte Carlo draws")
    with attributed(args.file), stages("identify added-mass", names) as stage:
        stage(names[0])
        est = estimate(parts, fluid, method=args.method, mesh=mesh,  # e.g. nothing to mesh
                       tick=lambda k, n: stage(names[1], f"{k} of {n}"))
    if args.method == "panel" and mesh is None:
        from geoauv.identify.panel import overlaps

        for a, b in overlaps(parts):
            sys.stderr.write(f"geoauv: note: wetted components {a!r} and {b!r} overlap: "
                             "panels inside the union make the panel result approximate\n")
    props = est.properties
    data = {
        "file": args.file, "mass_kg": props.mass, "volume_m3": props.volume,
        "weight_N": props.weight, "buoyancy_N": props.buoyancy,
        "net_buoyancy_N": props.net_buoyancy,
        "center_of_gravity_m": props.center_of_gravity.tolist(),
        "center_of_buoyancy_m": props.center_of_buoyancy.tolist(),
        "rigid_inertia_kg_m2": props.inertia.tolist(),
        "products_of_inertia_kg_m2": props.products_of_inertia.tolist(),
        "added": dict(zip(METRIC_NAMES, est.added.values.tolist(), strict=True)),
        "added_model_spread": dict(zip(METRIC_NAMES, est.added.spread.tolist(), strict=True)),
        "added_method": est.added.method,
        "metric": dict(zip(METRIC_NAMES, est.metric.tolist(), strict=True)),
        "metric_sigma": dict(zip(METRIC_NAMES, est.metric_sigma.tolist(), strict=True)),
    }
    if other is not None:
        data["compare"] = {"vehicle": other.name,
                           "metric": dict(zip(METRIC_NAMES, np.diag(other.metric).tolist(),
                                              strict=True))}
    if args.json:
        emit_json(data)
        return 0
    sig = est.sigma
    print(f"components {args.file}: {len(parts)} part(s), fluid density {fluid.density} kg/m^3")
    print(f"  mass {props.mass:.4g} +- {sig['mass']:.2g} kg, displaced volume "
          f"{props.volume * 1e3:.4g} +- {sig['volume'] * 1e3:.2g} L")
    print(f"  weight W {props.weight:.4g} N, buoyancy B {props.buoyancy:.4g} N, "
          f"B - W = {props.net_buoyancy:.4g} N")
    print(f"  centre of gravity {format_vector(props.center_of_gravity, 4)} m, centre of buoyancy "
          f"{format_vector(props.center_of_buoyancy, 4)} m (file frame); C_B - C_G = "
          f"{format_vector(props.center_of_buoyancy - props.center_of_gravity, 4)} m")
    print(f"  rigid-body inertia about C_G {format_vector(props.inertia, 4)} kg m^2 (products "
          f"{format_vector(props.products_of_inertia, 4)}, neglected)")
    head = f"  {'':4} {'rigid':>9} {'added':>9} {'total':>9} {'+-':>8}"
    print(head + (f" {other.name:>9} {'ratio':>6}" if other else ""))
    rigid = np.concatenate((np.full(3, props.mass), props.inertia))
    for k, name in enumerate(METRIC_NAMES):
        line = (f"  {name:4} {rigid[k]:9.4g} {est.added.values[k]:9.4g} {est.metric[k]:9.4g} "
                f"{est.metric_sigma[k]:8.2g}")
        if other is not None:
            theirs = other.metric[k, k]
            line += f" {theirs:9.4g} {est.metric[k] / theirs:6.2f}"
        print(line)
    print(f"  added mass: {est.added.method}")
    print("  (kg for m, kg m^2 for j; +- is 1 sigma: component sigmas and the added-mass "
          "method's spread)")
    return 0


def run_vehicle(args: argparse.Namespace) -> int:
    import numpy as np

    from geoauv.identify.checks import failures, verdict
    from geoauv.identify.project import STAGES, format_vector, identify_project, vehicle_toml
    from geoauv.progress import stages
    from geoauv.vehicle import Vehicle

    target = Path(args.out)
    if target.is_dir():
        raise InputError(f"--out {args.out}: is a folder: expected a vehicle file name")
    if target.suffix != ".toml":
        raise InputError(f"--out {args.out}: expected a .toml file name")
    OutputFile(target, "--out")  # where it cannot be written, refused before the work
    figures = OutputFolder(args.figures, "--figures") if args.figures else None
    with stages("identify vehicle", STAGES) as stage:
        result = identify_project(args.file, tuple(args.drop), stage)
    code = checks_verdict(result.checks, args.accept)
    if code:
        sys.stderr.write(f"geoauv: {args.out} not written\n")
        return code
    result = replace(result, accepted=tuple(failures(result.checks)))
    text = vehicle_toml(result)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        partial = target.with_suffix(".toml.partial")
        partial.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise InputError(f"--out {args.out}: cannot write: {exc.strerror}") from None
    try:
        Vehicle.load(partial)  # what we write must load, before it replaces anything
    except GeoauvError:
        partial.unlink()
        raise
    partial.replace(target)
    if figures is not None:
        from geoauv.identify.figures import plot_decay, plot_tow

        with figures as folder:
            if result.tow:
                plot_tow(result.tow, folder / "tow.png", accepted=args.accept)
            if result.decay:
                plot_decay(result.decay, folder / "decay.png", accepted=args.accept)
    v = result.vehicle
    print(f"wrote {target}: vehicle {v.name}, mass {v.mass:.4g} kg, B - W = "
          f"{v.net_buoyancy:.4g} N")
    print(f"  metric {format_vector(np.diag(v.metric), 4)}")
    print(f"  drag   {format_vector(v.drag, 4)} "
          f"(+- {format_vector(result.drag_sigma, 4)}, 1 sigma)")
    print(f"  self-checks: {verdict(result.checks)}"
          + (" (ACCEPTED, marked in the file)" if result.accepted else ""))
    print(f"  try: geoauv vehicle show {target}; geoauv mission run mission1 --vehicle {target} "
          f"--out runs/mission1-{Path(target).stem}")
    return 0


def run_synthesize(args: argparse.Namespace) -> int:
    from geoauv.identify.synthetic import SYNTHESIS_STAGES, write_examples
    from geoauv.progress import stages

    output = OutputFolder(args.out)
    with output as folder, stages("identify synthesize", SYNTHESIS_STAGES) as stage:
        write_examples(folder, args.components, args.seed, stage)
    for path in output.written:
        print(f"wrote {path}")
    return 0
