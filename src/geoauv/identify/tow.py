"""Translational drag from the falling-weight (tow) experiment of thesis Appendix B.

A string runs from the vehicle over a pulley at the water line and a second one h = 0.94 m
above the floor to a lead weight; the weight is dropped, its fall time t measured by stopwatch
and the string tension read off a scale (filmed). Drag is D = ½ C_D ρ A |ν| ν, the vehicle's
coefficient D_i = ½ C_D ρ A (kg/m).

Two models of a trial (docs/identification.md):

- ``steady`` (the thesis's): the fall is at constant speed, ν = h / t, and the drag force is the
  mean tension minus the pulley friction; D_i = F / ν².
- ``accelerating``: the weight starts from rest. With M = m_weight + m_i (the vehicle's mass
  plus added mass along the axis) and driving force F = m_weight g − friction,
  M dν/dt = F − D_i ν², so ν = v_t tanh(t/τ), x = (M / D_i) ln cosh(t/τ) with
  v_t = sqrt(F / D_i), τ = M / sqrt(F D_i); D_i solves x(t) = h.

Over the trials of an axis, D_i is the geometric mean of the trials' D_i with a Student-t
95 % confidence interval on the log scale (positive by construction; the spread of a ratio
estimate is multiplicative). Each trial is checked first (``trial_checks``): a fall time below
the drag-free fall or infinite (the weight never reached the floor) is impossible, a C_D above
CD_MAX is not a body's, and a trial far from the others on the log scale is an outlier; such
trials fail the axis's checks and can be dropped one by one (``drop``, CLI ``--drop AXIS:N``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq
from scipy.stats import t as student_t

from geoauv.errors import DataFileError, InputError
from geoauv.identify.checks import FAIL, PASS, SKIP, Check
from geoauv.tomlread import Reader, open_data_file
from geoauv.vehicle import GRAVITY

Array = NDArray[np.float64]
AXES = ("surge", "sway", "heave")
FORCE_UNITS = {"N": 1.0, "kgf": GRAVITY, "lbf": 0.45359237 * GRAVITY}
MASS_UNITS = {"kg": 1.0, "lb": 0.45359237}
MODELS = ("accelerating", "steady")
CD_MAX = 10.0  # no body's drag coefficient is this large (bluff bodies: 1-3)
OUTLIER_Z = 5.0  # robust z-score of log D against the other trials
OUTLIER_SCALE = 0.15  # least spread of log D assumed among trials (stopwatch scatter: 15 %)


@dataclass(frozen=True)
class Trial:
    weight: float  # kg of lead
    fall_time: float  # s (inf: the weight never reached the floor)
    tension: Array  # N, scale readings during the fall
    label: str = ""  # AXIS:N, N from 1 in file order


@dataclass(frozen=True)
class AxisData:
    axis: str
    area: float  # reference area (m^2)
    inertia: float | None  # m_i along the axis (kg), needed by the accelerating model
    trials: tuple[Trial, ...]


@dataclass(frozen=True)
class TowExperiment:
    file: str
    height: float
    density: float
    gravity: float
    friction: float  # N, pulley friction (subtracted)
    model: str
    synthetic: bool
    description: str
    axes: tuple[AxisData, ...]


@dataclass(frozen=True)
class AxisResult:
    """Per-trial and combined estimates for one axis (SI units)."""

    axis: str
    speed: Array  # m/s, ν per trial (mean speed h/t, or terminal speed when accelerating)
    force: Array  # N, drag force at that speed
    coefficient: Array  # D_i per trial used (kg/m)
    drag: float  # geometric mean of D_i
    sigma: float  # its standard error (D times the standard error of log D)
    interval: tuple[float, float]  # 95 % confidence interval of D_i
    drag_coefficient: float  # C_D = 2 D_i / (ρ A)
    drag_coefficient_interval: tuple[float, float]
    tension_check: Array  # mean measured tension / predicted one, per trial used
    labels: tuple[str, ...] = ()  # the trials used
    checks: tuple[Check, ...] = ()


def load_tow(path: str | Path) -> TowExperiment:
    """Read a drag-tow file (docs/identification.md); errors name file, field and value."""
    path = Path(path)
    top = open_data_file(path, "drag-tow")
    exp = top.table("experiment")
    force_unit = _choice(exp, "tension_unit", FORCE_UNITS, "N")
    mass_unit = _choice(exp, "weight_unit", MASS_UNITS, "kg")
    model = exp.text("model", "accelerating")
    if model not in MODELS:
        raise exp.fail("model", model, '"accelerating" or "steady"')
    axes_table = top.table("axis")
    axes = tuple(_axis(axes_table.table(name), name, FORCE_UNITS[force_unit],
                       MASS_UNITS[mass_unit]) for name in AXES if axes_table.has(name))
    if not axes:
        raise axes_table.fail("", list(axes_table.data), "one or more of [axis.surge], "
                              "[axis.sway], [axis.heave]")
    result = TowExperiment(
        file=str(path), height=exp.number("drop_height_m", "m", positive=True),
        density=exp.number("density_kg_m3", "kg/m^3", positive=True, default=1000.0),
        gravity=exp.number("gravity_m_s2", "m/s^2", positive=True, default=GRAVITY),
        friction=exp.number("pulley_friction_N", "N", nonneg=True, default=0.0),
        model=model, synthetic=exp.flag("synthetic", False),
        description=exp.text("description", ""), axes=axes)
    for reader in (top, exp, axes_table):
        reader.finish()
    return result


def _choice(table: Reader, key: str, options: dict, default: str) -> str:
    value = table.text(key, default)
    if value not in options:
        raise table.fail(key, value, "one of " + ", ".join(options))
    return value


def _fall_time(t: Reader) -> float:
    """``fall_time_s``: a positive number of seconds, or ``inf`` for a weight that never reached
    the floor (kept, so that the trial is flagged by its check and can be dropped alone)."""
    if t.get("fall_time_s") == math.inf:
        return math.inf
    return t.number("fall_time_s", "s", positive=True)


def _axis(table: Reader, name: str, force_unit: float, mass_unit: float) -> AxisData:
    entries = table.get("trial")
    if not isinstance(entries, list) or not entries:
        raise table.fail("trial", entries, f"one or more [[axis.{name}.trial]] tables")
    trials = []
    for k, entry in enumerate(entries):
        t = Reader(entry, table.file, f"{table.prefix}trial[{k}].", DataFileError)
        readings = t.vector("tension", None, "scale readings", positive=True)
        if not readings:
            raise t.fail("tension", [], "at least one scale reading")
        trials.append(Trial(weight=t.number("weight", "lead mass", positive=True) * mass_unit,
                            fall_time=_fall_time(t),
                            tension=np.array(readings) * force_unit, label=f"{name}:{k + 1}"))
        t.finish()
    data = AxisData(axis=name, area=table.number("reference_area_m2", "m^2", positive=True),
                    inertia=table.number("inertia_kg", "kg", positive=True, default=None),
                    trials=tuple(trials))
    table.finish()
    return data


def fall_distance(time: float, drag: float, force: float, inertia: float) -> float:
    """Distance (m) fallen after ``time`` s from rest: (M/D) ln cosh(t sqrt(F D)/M)."""
    x = time * np.sqrt(force * drag) / inertia
    return inertia / drag * (x + np.log1p(np.exp(-2.0 * x)) - np.log(2.0))


def _accelerating_trial(trial: Trial, exp: TowExperiment, axis: AxisData) -> tuple[float, float,
                                                                                 float]:
    """(terminal speed, driving force, D_i) of one trial from rest; D_i = nan when no drag can
    explain the fall time (``impossible`` says why)."""
    force = trial.weight * exp.gravity - exp.friction
    if force <= 0:
        raise DataFileError(f"{exp.file}: axis {axis.axis}: weight_kg = {trial.weight:.4g}: "
                            f"expected a weight above {exp.friction / exp.gravity:.4g} kg, "
                            f"which the pulley friction {exp.friction} N holds back")
    inertia = trial.weight + axis.inertia
    if impossible(trial, exp, axis):
        return float("nan"), force, float("nan")
    upper = 1.0
    while fall_distance(trial.fall_time, upper, force, inertia) > exp.height:
        upper *= 10.0
    drag = brentq(lambda d: fall_distance(trial.fall_time, d, force, inertia) - exp.height,
                  upper * 1e-12, upper, xtol=1e-14, rtol=1e-12)
    return float(np.sqrt(force / drag)), force, float(drag)


def impossible(trial: Trial, exp: TowExperiment, axis: AxisData) -> str:
    """Why no drag explains the trial ('' when one does): an infinite fall time, or one below
    the drag-free fall time sqrt(2 h M / F) (accelerating model)."""
    if not np.isfinite(trial.fall_time):
        return "fall_time_s = inf: the weight never reached the floor"
    if exp.model != "accelerating":
        return ""
    force = trial.weight * exp.gravity - exp.friction
    free = float(np.sqrt(2.0 * exp.height * (trial.weight + axis.inertia) / force))
    if trial.fall_time <= free:
        return (f"fall time {trial.fall_time:.4g} s is below the drag-free fall time "
                f"{free:.4g} s over {exp.height} m: impossible (a stopwatch slip?)")
    return ""


def _steady_trial(trial: Trial, exp: TowExperiment) -> tuple[float, float, float]:
    if not np.isfinite(trial.fall_time):
        return 0.0, float("nan"), float("nan")
    speed = exp.height / trial.fall_time
    force = float(np.mean(trial.tension)) - exp.friction
    if force <= 0:
        raise DataFileError(f"{exp.file}: mean tension {np.mean(trial.tension):.4g} N: expected "
                            f"more than the pulley friction {exp.friction} N")
    return speed, force, force / speed**2


def analyse_axis(exp: TowExperiment, axis: AxisData, drop: frozenset[str] = frozenset()
                 ) -> AxisResult:
    """D_i of one axis from its trials under the experiment's model, with the checks; the
    trials labelled in ``drop`` (AXIS:N) are left out."""
    if exp.model == "accelerating" and axis.inertia is None:
        raise DataFileError(f"{exp.file}: field 'axis.{axis.axis}.inertia_kg' is missing: the "
                            "accelerating model needs the vehicle's mass plus added mass along "
                            "the axis (or use model = \"steady\")")
    kept = [tr for tr in axis.trials if tr.label not in drop]
    checks = [Check("trial", tr.label, SKIP, "dropped (--drop)") for tr in axis.trials
              if tr.label in drop]
    rows = np.array([_accelerating_trial(tr, exp, axis) if exp.model == "accelerating"
                     else _steady_trial(tr, exp) for tr in kept]).reshape(-1, 3)
    checks += trial_checks(exp, axis, kept, rows[:, 2])
    good = [k for k, c in enumerate(checks[len(axis.trials) - len(kept):])
            if c.status == PASS]
    use = np.array(good, dtype=int)
    speed, force, coeff = rows[use].T if use.size else (np.zeros(0),) * 3
    mean, sigma, interval = _log_mean(coeff)
    if coeff.size < 2:
        checks.append(Check("trials", axis.axis, FAIL, f"{coeff.size} usable trial(s): at least "
                            "2 are needed for an interval"))
    scale = 2.0 / (exp.density * axis.area)
    return AxisResult(axis=axis.axis, speed=speed, force=force, coefficient=coeff, drag=mean,
                      sigma=sigma, interval=interval, drag_coefficient=mean * scale,
                      drag_coefficient_interval=(interval[0] * scale, interval[1] * scale),
                      tension_check=_tension_check(exp, axis, [kept[k] for k in good], coeff),
                      labels=tuple(kept[k].label for k in good), checks=tuple(checks))


def _log_mean(coeff: Array) -> tuple[float, float, tuple[float, float]]:
    """Geometric mean, its 1-σ (D σ_log) and the 95 % Student-t interval on the log scale."""
    if coeff.size == 0:
        return float("nan"), float("nan"), (float("nan"), float("nan"))
    logs = np.log(coeff)
    centre = float(np.exp(logs.mean()))
    if coeff.size < 2:
        return centre, float("nan"), (float("nan"), float("nan"))
    se = float(logs.std(ddof=1) / np.sqrt(coeff.size))
    half = float(student_t.ppf(0.975, coeff.size - 1) * se)
    return centre, centre * se, (float(np.exp(logs.mean() - half)),
                                 float(np.exp(logs.mean() + half)))


def trial_checks(exp: TowExperiment, axis: AxisData, trials: list[Trial],
                 coeff: Array) -> list[Check]:
    """Per trial: impossible (no D explains it), C_D above CD_MAX, or an outlier: |log D_i -
    median of the others| over max(1.4826 MAD of the others, OUTLIER_SCALE) above OUTLIER_Z."""
    out = []
    scale = 2.0 / (exp.density * axis.area)
    logs = np.log(np.where(np.isfinite(coeff), coeff, np.nan))
    for k, (tr, d) in enumerate(zip(trials, coeff, strict=True)):
        why = impossible(tr, exp, axis) if not np.isfinite(d) else ""
        if not np.isfinite(d):
            out.append(Check("trial", tr.label, FAIL, (why or "no finite drag explains it")
                             + f"; leave it out with --drop {tr.label}"))
            continue
        if d * scale > CD_MAX:
            out.append(Check("trial", tr.label, FAIL,
                             f"D = {d:.4g} kg/m is C_D = {d * scale:.3g} > {CD_MAX:g}: no "
                             "body drags that much (did the weight catch or never reach the "
                             f"floor? fall time {tr.fall_time:.4g} s); --drop {tr.label}"))
            continue
        others = np.delete(logs, k)
        others = others[np.isfinite(others)]
        if others.size >= 2:
            centre = float(np.median(others))
            spread = max(1.4826 * float(np.median(np.abs(others - centre))), OUTLIER_SCALE)
            z = abs(logs[k] - centre) / spread
            if z > OUTLIER_Z:
                out.append(Check("trial", tr.label, FAIL,
                                 f"D = {d:.4g} kg/m is {np.exp(logs[k] - centre):.3g} x the "
                                 f"median {np.exp(centre):.4g} of the other trials (robust z "
                                 f"{z:.3g} > {OUTLIER_Z:g}): an outlier; --drop {tr.label}"))
                continue
        out.append(Check("trial", tr.label, PASS, f"D = {d:.4g} kg/m, C_D = {d * scale:.3g}"))
    return out


def parse_drops(texts: list[str], exp: TowExperiment) -> frozenset[str]:
    """--drop AXIS:N values (N from 1 in file order), each naming a trial of the file."""
    labels = {tr.label for axis in exp.axes for tr in axis.trials}
    for text in texts:
        if text not in labels:
            raise InputError(f"no such trial in {exp.file}: expected AXIS:N, one "
                             f"of {', '.join(sorted(labels))}", field="drop", value=text)
    return frozenset(texts)


def _tension_check(exp: TowExperiment, axis: AxisData, trials: list[Trial],
                   coeff: Array) -> Array:
    """Measured mean tension over the tension the model predicts, per trial (1 = consistent).

    Steady: the tension equals the weight less friction. Accelerating: the string pulls the
    vehicle with m_i a + D_i ν² = F m_i/M + D_i ν² m_weight/M, averaged over the fall.
    """
    out = []
    for trial, d in zip(trials, coeff, strict=True):
        force = trial.weight * exp.gravity - exp.friction
        if exp.model == "steady":
            predicted = force
        else:
            inertia = trial.weight + axis.inertia
            times = np.linspace(0.0, trial.fall_time, 201)
            v = np.sqrt(force / d) * np.tanh(times * np.sqrt(force * d) / inertia)
            pull = force * axis.inertia / inertia + d * v * v * trial.weight / inertia
            predicted = float(np.mean(pull))
        out.append(float(np.mean(trial.tension)) / predicted)
    return np.array(out)


def analyse(exp: TowExperiment, drop: frozenset[str] = frozenset()) -> tuple[AxisResult, ...]:
    """Every axis of the experiment (trials labelled in ``drop`` left out)."""
    return tuple(analyse_axis(exp, axis, drop) for axis in exp.axes)
