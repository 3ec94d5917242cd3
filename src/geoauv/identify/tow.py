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

Over the trials of an axis, D_i is reported as the mean with its standard error and a
Student-t 95 % confidence interval.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq
from scipy.stats import t as student_t

from geoauv.errors import DataFileError
from geoauv.tomlread import Reader, open_data_file
from geoauv.vehicle import GRAVITY

Array = NDArray[np.float64]
AXES = ("surge", "sway", "heave")
FORCE_UNITS = {"N": 1.0, "kgf": GRAVITY, "lbf": 0.45359237 * GRAVITY}
MASS_UNITS = {"kg": 1.0, "lb": 0.45359237}
MODELS = ("accelerating", "steady")


@dataclass(frozen=True)
class Trial:
    weight: float  # kg of lead
    fall_time: float  # s
    tension: Array  # N, scale readings during the fall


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
    coefficient: Array  # D_i per trial (kg/m)
    drag: float  # mean D_i
    sigma: float  # standard error of the mean
    interval: tuple[float, float]  # 95 % confidence interval of D_i
    drag_coefficient: float  # C_D = 2 D_i / (ρ A)
    drag_coefficient_interval: tuple[float, float]
    tension_check: Array  # mean measured tension / predicted one, per trial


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
                            fall_time=t.number("fall_time_s", "s", positive=True),
                            tension=np.array(readings) * force_unit))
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
    """(terminal speed, driving force, D_i) of one trial from rest."""
    force = trial.weight * exp.gravity - exp.friction
    if force <= 0:
        raise DataFileError(f"{exp.file}: axis {axis.axis}: a {trial.weight:.4g} kg weight does "
                            f"not overcome the pulley friction {exp.friction} N")
    inertia = trial.weight + axis.inertia
    free_fall = 0.5 * force / inertia * trial.fall_time**2  # the distance with no drag at all
    if free_fall <= exp.height:
        raise DataFileError(
            f"{exp.file}: axis {axis.axis}: fall time {trial.fall_time} s is too short: even "
            f"without drag the weight falls only {free_fall:.3f} m < {exp.height} m")
    upper = 1.0
    while fall_distance(trial.fall_time, upper, force, inertia) > exp.height:
        upper *= 10.0
    drag = brentq(lambda d: fall_distance(trial.fall_time, d, force, inertia) - exp.height,
                  upper * 1e-12, upper, xtol=1e-14, rtol=1e-12)
    return float(np.sqrt(force / drag)), force, float(drag)


def _steady_trial(trial: Trial, exp: TowExperiment) -> tuple[float, float, float]:
    speed = exp.height / trial.fall_time
    force = float(np.mean(trial.tension)) - exp.friction
    if force <= 0:
        raise DataFileError(f"{exp.file}: mean tension {np.mean(trial.tension):.4g} N does not "
                            f"exceed the pulley friction {exp.friction} N")
    return speed, force, force / speed**2


def analyse_axis(exp: TowExperiment, axis: AxisData) -> AxisResult:
    """D_i of one axis from its trials under the experiment's model."""
    if exp.model == "accelerating" and axis.inertia is None:
        raise DataFileError(f"{exp.file}: field 'axis.{axis.axis}.inertia_kg' is missing: the "
                            "accelerating model needs the vehicle's mass plus added mass along "
                            "the axis (or use model = \"steady\")")
    rows = np.array([_accelerating_trial(tr, exp, axis) if exp.model == "accelerating"
                     else _steady_trial(tr, exp) for tr in axis.trials])
    speed, force, coeff = rows.T
    n = coeff.size
    mean = float(coeff.mean())
    sigma = float(coeff.std(ddof=1) / np.sqrt(n)) if n > 1 else float("nan")
    half = float(student_t.ppf(0.975, n - 1) * sigma) if n > 1 else float("nan")
    scale = 2.0 / (exp.density * axis.area)
    return AxisResult(axis=axis.axis, speed=speed, force=force, coefficient=coeff, drag=mean,
                      sigma=sigma, interval=(mean - half, mean + half),
                      drag_coefficient=mean * scale,
                      drag_coefficient_interval=((mean - half) * scale, (mean + half) * scale),
                      tension_check=_tension_check(exp, axis, coeff))


def _tension_check(exp: TowExperiment, axis: AxisData, coeff: Array) -> Array:
    """Measured mean tension over the tension the model predicts, per trial (1 = consistent).

    Steady: the tension equals the weight less friction. Accelerating: the string pulls the
    vehicle with m_i a + D_i ν² = F m_i/M + D_i ν² m_weight/M, averaged over the fall.
    """
    out = []
    for trial, d in zip(axis.trials, coeff, strict=True):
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


def analyse(exp: TowExperiment) -> tuple[AxisResult, ...]:
    """Every axis of the experiment."""
    return tuple(analyse_axis(exp, axis) for axis in exp.axes)
