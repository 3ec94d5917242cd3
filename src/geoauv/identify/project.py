"""From experiments to a vehicle file: components, drag tow and free decay combined.

An identification project (docs/identification.md) names a component file (mass properties,
strip-theory added mass), a drag-tow file (D1..D3) and a decay file (D4..D6, optionally z_B),
and where the thrusters come from. The steps run in order, each feeding the next: the tow's
accelerating model uses the metric from the components, the decay fit simulates the vehicle
with the metric, centres and translational drag found so far. The result is written as a
vehicle TOML file with every estimated value's uncertainty as a comment.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from geoauv.errors import DataFileError, GeoauvError, InputError, attributed
from geoauv.identify.checks import Check
from geoauv.identify.components import load_components
from geoauv.identify.decay import DecayFit, ballasted, fit_decay, load_decay
from geoauv.identify.estimate import Estimate, estimate
from geoauv.identify.tow import AxisResult, TowExperiment, analyse, load_tow, parse_drops
from geoauv.tomlread import Reader, open_data_file
from geoauv.tomlwrite import Commented, Table, dumps
from geoauv.vehicle import SIZE_M, Thruster, Vehicle, load_referenced, vehicle_document

AXIS_INDEX = {"surge": 0, "sway": 1, "heave": 2}


@dataclass(frozen=True)
class Identified:
    """The identified vehicle and what it came from."""

    vehicle: Vehicle
    estimate: Estimate
    tow: tuple[AxisResult, ...]
    decay: DecayFit | None
    drag_sigma: np.ndarray  # 1-σ of D1..D6 (nan where not identified)
    sources: dict[str, str]
    accepted: tuple[Check, ...] = ()  # failed checks the user accepted (--accept)

    @property
    def checks(self) -> tuple[Check, ...]:
        """Every self-check of the tow and decay fits."""
        return tuple(c for r in self.tow for c in r.checks) + (self.decay.checks if self.decay
                                                                else ())


def vehicle_from_estimate(est: Estimate, name: str, description: str, source: str,
                          thrusters: tuple[Thruster, ...], drag: np.ndarray,
                          dimensions: tuple[float, float, float]) -> Vehicle:
    """A vehicle with body origin at the components' centre of gravity (positions shifted)."""
    props = est.properties
    cg = props.center_of_gravity
    moved = tuple(replace(t, position=tuple(float(v) for v in np.array(t.position) - cg))
                  for t in thrusters)
    metric = np.diag(est.metric)
    return Vehicle(name=name, description=description, source=source, mass=props.mass,
                   weight=props.weight, buoyancy=props.buoyancy,
                   center_of_gravity=(0.0, 0.0, 0.0),
                   center_of_buoyancy=tuple(float(v) for v in props.center_of_buoyancy - cg),
                   dimensions=dimensions, metric=metric, drag=np.asarray(drag, dtype=float),
                   thrusters=moved)


STAGES = ("reading", "added mass", "drag tow", "decay fit")  # the steps of identify_project


def identify_project(path: str | Path, drop: tuple[str, ...] = (),
                     stage: Callable[[str], None] = lambda name: None) -> Identified:
    """Run an identification project file end to end (tow trials AXIS:N in ``drop`` left
    out); ``stage(name)`` is told each of :data:`STAGES` as it begins (progress)."""
    stage("reading")
    path = Path(path)
    top = open_data_file(path, "identification project")
    head = top.table("vehicle")
    src = top.table("sources")
    files = {key: path.parent / src.text(key) for key in ("components", "drag_tow", "decay")
             if src.has(key)}
    if "components" not in files:
        raise DataFileError(f"{path}: missing field 'sources.components' (the component file)")
    base = _thruster_source(src, path)
    name = head.text("name")
    description = head.text("description", "identified by geoauv identify vehicle")
    parts, fluid = load_components(files["components"])
    tow_file = load_tow(files["drag_tow"]) if "drag_tow" in files else None
    if drop and tow_file is None:
        raise InputError(f"{path} has no drag-tow file (sources.drag_tow): "
                         "expected no trials dropped", field="drop", value=drop[0])
    drops = parse_drops(list(drop), tow_file) if tow_file else frozenset()  # before the work
    method = src.text("added_mass_method", "strip")
    if method not in ("strip", "panel"):
        raise src.fail("added_mass_method", method, '"strip" or "panel"')
    dims = (head.vector("dimensions_m", 3, "", rng=SIZE_M) if head.has("dimensions_m")
            else _bounding_box(parts))
    for reader in (top, head, src):
        reader.finish()
    if "decay" in files:  # a bad decay file is refused before the work, not after it
        load_decay(files["decay"], base)
    stage("added mass")
    with attributed(str(files["components"])):  # e.g. no wetted component to mesh
        est = estimate(parts, fluid, method=method)
    drag, sigma = np.array(base.drag, dtype=float), np.full(6, np.nan)
    vehicle = vehicle_from_estimate(est, name, description, f"geoauv identify vehicle {path}",
                                    base.thrusters, drag, dims)
    tow = ()
    if tow_file is not None:
        stage("drag tow")
        experiment = with_axis_inertia(tow_file, ballasted(vehicle))
        tow = analyse(experiment, drops)
        for result in tow:
            drag[AXIS_INDEX[result.axis]] = result.drag
            sigma[AXIS_INDEX[result.axis]] = result.sigma
        vehicle = replace(vehicle, drag=drag.copy())
    fit = None
    if "decay" in files:
        stage("decay fit")
        fit = fit_decay(load_decay(files["decay"], vehicle))
        for k in range(3):
            if f"D{4 + k}" in fit.names:
                drag[3 + k] = fit.value(f"D{4 + k}")
                sigma[3 + k] = fit.sigma[fit.names.index(f"D{4 + k}")]
        vehicle = replace(vehicle, drag=drag.copy())
        if "z_B" in fit.names:
            cb = list(vehicle.center_of_buoyancy)
            cb[2] = fit.value("z_B")
            vehicle = replace(vehicle, center_of_buoyancy=tuple(cb))
    return Identified(vehicle=vehicle, estimate=est, tow=tow, decay=fit, drag_sigma=sigma,
                      sources={k: str(v) for k, v in files.items()} | {"thrusters": base.path})


def _thruster_source(src: Reader, path: Path) -> Vehicle:
    """The vehicle whose motors and thrusters are copied (positions in the components' frame)."""
    try:
        return load_referenced(src.text("thrusters_from", "lauv"), path.parent)
    except GeoauvError as exc:
        raise DataFileError(f"{path}: field 'sources.thrusters_from': {exc}") from None


def with_axis_inertia(tow: TowExperiment, vehicle: Vehicle) -> TowExperiment:
    """Fill each axis's m_i from the metric of the vehicle trimmed neutral (as it was towed)
    where the tow file gives none."""
    axes = tuple(a if a.inertia is not None else
                 replace(a, inertia=float(vehicle.metric[AXIS_INDEX[a.axis],
                                                          AXIS_INDEX[a.axis]]))
                 for a in tow.axes)
    return replace(tow, axes=axes)


def _bounding_box(parts) -> tuple[float, float, float]:
    low = np.min([np.array(p.position) - 0.5 * np.array(p.size) for p in parts], axis=0)
    high = np.max([np.array(p.position) + 0.5 * np.array(p.size) for p in parts], axis=0)
    return tuple(float(v) for v in np.round(high - low, 4))


def _pm(value: float, sigma: float, unit: str, how: str) -> str:
    if not np.isfinite(sigma):
        return f"not identified: copied from the thruster source ({how})"
    return f"+- {sigma:.2g} {unit} (1 sigma, {how})"


def vehicle_toml(result: Identified, drag_note: str | None = None) -> str:
    """The identified vehicle as a vehicle file, uncertainties as comments (``drag_note``
    replaces the drag comments, e.g. for a synthetic truth); every number at full precision."""
    v, est = result.vehicle, result.estimate
    sig, props = est.sigma, est.properties
    header = [
        "Vehicle identified by `geoauv identify vehicle` from",
        f"{', '.join(result.sources.values())}.",
        "Frames: body axes b1 fore, b2 starboard, b3 keel; origin at the centre of gravity",
        "(component positions shifted by the CG found). Units SI. 1-sigma uncertainties in",
        "comments: Monte Carlo over the component sigmas; strip-theory model spread in",
        "quadrature for the metric; standard error over trials (tow) and least squares",
        "(decay) for drag.",
    ]
    if result.accepted:
        header += ["ACCEPTED DESPITE FAILED CHECKS (--accept); do not trust these entries:"]
        header += [f"  {c.subject}: {c.name}: {c.detail}" for c in result.accepted]
    doc = vehicle_document(v)
    mass = doc["mass"]
    cb_sigma = (f"{result.decay.sigma[result.decay.names.index('z_B')]:.2g} m in z (decay fit)"
                if result.decay and "z_B" in result.decay.names
                else f"{format_vector(sig['center_of_buoyancy'], 2)} m")
    notes = {"mass_kg": f"+- {sig['mass']:.2g} kg", "weight_N": f"+- {sig['weight']:.2g} N",
             "buoyancy_N": f"+- {sig['buoyancy']:.2g} N; B - W = {v.net_buoyancy:.4g} N",
             "center_of_gravity_m": f"components' CG at {format_vector(props.center_of_gravity)}"
             f" m +- {format_vector(sig['center_of_gravity'], 2)} m",
             "center_of_buoyancy_m": f"+- {cb_sigma}"}
    for key, note in notes.items():
        mass[key] = Commented(mass[key], note)
    names = ("m1", "m2", "m3", "j1", "j2", "j3")
    doc["metric"] = Table(doc["metric"], comment=(
        f"rigid body + added mass by {est.added.method} (every entry m1..j3); uncertainty: "
        + ", ".join(f"{n} +- {s:.2g}" for n, s in zip(names, est.metric_sigma, strict=True))))
    d, ds = v.drag, result.drag_sigma
    drag_lines = []
    for k in range(6):
        how = "falling-weight tow" if k < 3 else "free-decay fit"
        unit = "kg/m" if k < 3 else "kg m^2"
        drag_lines.append(f"D{k + 1} = {d[k]:.6g} {drag_note or _pm(d[k], ds[k], unit, how)}")
    doc["drag"] = Table(doc["drag"], comment="\n".join(drag_lines))
    doc["uncertainty"] = _uncertainty_tables(result)
    return dumps(doc, header="\n".join(header))


def _uncertainty_tables(result: Identified) -> Table:
    """The 1-sigma values above, machine-readable: an [uncertainty] table that
    `geoauv robust --from-identified` samples (docs/robust.md). Positive quantities (metric,
    drag, weight, buoyancy) as log-normal with log10 sigma = sigma / (value ln 10), the same
    1-sigma to first order and never <= 0; centres as normal, absolute."""
    v, sig, est = result.vehicle, result.estimate.sigma, result.estimate
    cb = np.array(sig["center_of_buoyancy"], dtype=float)
    if result.decay and "z_B" in result.decay.names:
        cb[2] = result.decay.sigma[result.decay.names.index("z_B")]
    names = ("m1", "m2", "m3", "j1", "j2", "j3")
    positive = {"mass.weight_N": (sig["weight"], v.weight),
                "mass.buoyancy_N": (sig["buoyancy"], v.buoyancy),
                **{f"metric.{n}": (s, m) for n, s, m in zip(names, est.metric_sigma,
                                                            np.diag(v.metric), strict=True)},
                **{f"drag.D{k + 1}": (s, d) for k, (s, d) in enumerate(
                    zip(result.drag_sigma, v.drag, strict=True))}}
    entries = {name: (float(np.ravel(s)[0]) / (float(x) * np.log(10.0)), "log10")
               for name, (s, x) in positive.items() if float(x) > 0}
    for group, values in (("center_of_gravity", sig["center_of_gravity"]),
                          ("center_of_buoyancy", cb)):
        entries |= {f"{group}.{a}": (float(s), "absolute")
                    for a, s in zip("xyz", values, strict=True)}
    return Table({name: {"distribution": "normal", "sigma": value, "scale": scale}
                  for name, (value, scale) in entries.items()
                  if np.isfinite(value) and value > 0},
                 comment="1-sigma of the values above, for geoauv robust --from-identified")


def format_vector(values, digits: int = 6) -> str:
    """[a, b, c] with ``digits`` significant digits, round-off zeros shown as 0."""
    return "[" + ", ".join(f"{_clean(x):.{digits}g}" for x in values) + "]"


def _clean(value: float) -> float:
    """Round-off of a symmetric sum (1e-19 m) printed as the zero it is."""
    return 0.0 if abs(value) < 1e-12 else float(value)
