"""Rotational drag from free-decay records (thesis Appendix B), fitted by least squares.

Roll and pitch: the vehicle is held at an angle with its thrusters off and released; it rights
itself under the restoring couple of gravity and buoyancy, damped by -D_k |Ω_k| Ω_k. Yaw: the
thrusters spin it up to a steady rate, are killed, and the spin decays under drag alone. A
gyro on the axis records Ω_k (deg/s) against time (s), t = 0 at release.

Each record is simulated with the full dynamics of the vehicle model (eq. 2.2; geoauv.simulate
with no thrust) from the release state, and D4, D5, D6 (those with records), optionally the
vertical offset of the centre of buoyancy, and each yaw record's release rate are fitted by
``scipy.optimize.least_squares`` to the measured rate less the gyro bias (estimated from the
samples before release, and by default refined per record as a nuisance parameter: a gyro
that reads in whole deg/s biases the still-time mean by a few hundredths). Confidence intervals
are ±t(0.975, n-p) standard errors from the covariance s² (JᵀJ)⁻¹ at the optimum, inflated
by the residuals' integrated autocorrelation time (equal variance assumed).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares
from scipy.stats import t as student_t

from geoauv import se3
from geoauv.errors import DataFileError, GeoauvError
from geoauv.simulate import integrate
from geoauv.tomlread import Reader, open_data_file
from geoauv.vehicle import GRAVITY, Vehicle, load_referenced

Array = NDArray[np.float64]
AXES = ("roll", "pitch", "yaw")
FIT_RTOL = 1e-8
MIN_SAMPLES = 10
DIFF_STEP = 1e-4  # relative finite-difference step: well above the integrator's 1e-8 noise


@dataclass(frozen=True)
class Record:
    """One decay record: the axis, the release angle (rad; roll/pitch) and the samples."""

    name: str
    axis: int  # 0 roll, 1 pitch, 2 yaw
    release_angle: float
    time: Array  # s, t >= 0 after release
    rate: Array  # rad/s, bias removed
    bias: float  # rad/s, subtracted


@dataclass(frozen=True)
class DecayExperiment:
    file: str
    vehicle: Vehicle | None
    neutral_ballast: bool
    fit_buoyancy_offset: bool
    fit_gyro_bias: bool
    synthetic: bool
    description: str
    records: tuple[Record, ...]


@dataclass(frozen=True)
class DecayFit:
    """Fitted parameters with 1-σ errors and 95 % intervals (names: D4, D5, D6, z_B, r0 ...)."""

    names: tuple[str, ...]
    values: Array
    sigma: Array
    interval: Array  # (p, 2)
    residual_rms: float  # rad/s
    records: tuple[Record, ...]
    fitted: tuple[Array, ...]  # rad/s, model rate at each record's times

    def value(self, name: str) -> float:
        return float(self.values[self.names.index(name)])


def load_decay(path: str | Path, vehicle: Vehicle | None = None) -> DecayExperiment:
    """Read a decay file and its CSV records; ``vehicle`` overrides the file's model vehicle."""
    path = Path(path)
    top = open_data_file(path, "decay")
    exp = top.table("experiment")
    named = exp.text("vehicle", None) if exp.has("vehicle") else None
    if vehicle is None and named is not None:  # a vehicle given by the caller wins
        try:
            vehicle = load_referenced(named, path.parent)
        except GeoauvError as exc:
            raise DataFileError(f"{path}: field 'experiment.vehicle': {exc}") from None
    if vehicle is None:
        raise DataFileError(f"{path}: missing field 'experiment.vehicle' (the model vehicle: a "
                            "shipped name or a vehicle file)")
    entries = top.get("record")
    if not isinstance(entries, list) or not entries:
        raise top.fail("record", entries, "one or more [[record]] tables")
    records = tuple(_record(Reader(e, str(path), f"record[{k}].", DataFileError), path.parent)
                    for k, e in enumerate(entries))
    result = DecayExperiment(
        file=str(path), vehicle=vehicle, neutral_ballast=exp.flag("neutral_ballast", True),
        fit_buoyancy_offset=exp.flag("fit_buoyancy_offset", False),
        fit_gyro_bias=exp.flag("fit_gyro_bias", True),
        synthetic=exp.flag("synthetic", False), description=exp.text("description", ""),
        records=records)
    top.finish()
    exp.finish()
    return result


def _record(r: Reader, folder: Path) -> Record:
    axis = r.text("axis")
    if axis not in AXES:
        raise r.fail("axis", axis, "roll, pitch or yaw")
    k = AXES.index(axis)
    angle = 0.0
    if k < 2:
        angle = np.radians(r.number("release_angle_deg", "deg"))
        if not 0 < abs(angle) < np.pi / 2:
            raise r.fail("release_angle_deg", np.degrees(angle), "a non-zero angle within ±90")
    elif r.has("release_angle_deg"):
        raise r.fail("release_angle_deg", r.get("release_angle_deg"),
                     "nothing: a yaw record starts from a steady spin (its rate is fitted)")
    csv_name = r.text("data")
    time, rate = read_gyro_csv(folder / csv_name, f"{r.file}: field '{r.prefix}data'")
    before, after = time < 0, time >= 0
    if r.has("gyro_bias_deg_s"):
        bias = np.radians(r.number("gyro_bias_deg_s", "deg/s"))
    else:
        bias = float(np.mean(rate[before])) if before.any() else 0.0
    if after.sum() < MIN_SAMPLES:
        raise r.fail("data", csv_name, f"at least {MIN_SAMPLES} samples at t >= 0 (after "
                     "release)")
    r.finish()
    return Record(name=f"{axis} ({csv_name})", axis=k, release_angle=float(angle),
                  time=time[after], rate=rate[after] - bias, bias=float(bias))


def read_gyro_csv(path: Path, where: str) -> tuple[Array, Array]:
    """Columns time_s, rate_deg_s (header required) -> times (s) and rates (rad/s)."""
    if not path.is_file():
        raise DataFileError(f"{where}: {path}: no such data file")
    with path.open(newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(row for row in handle if not row.startswith("#")))
    if not rows or [c.strip() for c in rows[0][:2]] != ["time_s", "rate_deg_s"]:
        raise DataFileError(f"{path}: header {rows[0] if rows else []}: expected time_s,rate_deg_s")
    values = []
    for line, row in enumerate(rows[1:], start=2):
        try:
            values.append((float(row[0]), float(row[1])))
        except (ValueError, IndexError):
            raise DataFileError(f"{path}: row {line} = {row}: expected two numbers "
                                "(time_s, rate_deg_s)") from None
    data = np.array(values, dtype=float).reshape(-1, 2)
    if not np.all(np.isfinite(data)):
        raise DataFileError(f"{path}: non-finite values: expected numbers")
    if np.any(np.diff(data[:, 0]) <= 0):
        row = int(np.argmax(np.diff(data[:, 0]) <= 0)) + 3
        raise DataFileError(f"{path}: row {row}: time_s does not increase")
    return data[:, 0], np.radians(data[:, 1])


def ballasted(vehicle: Vehicle) -> Vehicle:
    """The vehicle trimmed neutral for the experiment: lead of B − W at its centre of gravity
    (weight = buoyancy, mass and translational metric grow by (B − W)/g; couple unchanged)."""
    extra = max(vehicle.net_buoyancy, 0.0) / GRAVITY
    metric = np.array(vehicle.metric, dtype=float)
    metric[[0, 1, 2], [0, 1, 2]] += extra
    return replace(vehicle, mass=vehicle.mass + extra, weight=max(vehicle.weight,
                                                                  vehicle.buoyancy),
                   metric=metric)


def simulate_record(vehicle: Vehicle, record: Record, release_rate: float = 0.0) -> Array:
    """Model body rate Ω_axis (rad/s) at the record's times, from release at rest (roll,
    pitch) or spinning at ``release_rate`` (yaw)."""
    euler = np.zeros(3)
    if record.axis < 2:
        euler[record.axis] = record.release_angle
    y0 = np.zeros(13)
    y0[2] = 2.0  # depth (m): no free surface in the model, any depth is the same
    y0[3:7] = se3.euler_to_quat(euler)
    y0[10 + record.axis] = release_rate
    result = integrate(vehicle, lambda t: (0.0,) * 6, y0, 0.0, float(record.time[-1]),
                       record.time, FIT_RTOL, FIT_RTOL * 1e-3)
    return result.body_velocity[:, 3 + record.axis]


def fit_decay(exp: DecayExperiment) -> DecayFit:
    """Least-squares fit of the rotational drags (and z_B, yaw release rates, gyro biases).

    The drags are fitted as log D (positive, scale-free), each started from the best of a
    coarse grid over four decades; the others start from the data (release rate: the first
    samples; bias: zero beyond the pre-release estimate).
    """
    base = ballasted(exp.vehicle) if exp.neutral_ballast else exp.vehicle
    axes = sorted({r.axis for r in exp.records})
    yaw = [k for k, r in enumerate(exp.records) if r.axis == 2]
    if exp.fit_buoyancy_offset and not any(r.axis < 2 for r in exp.records):
        raise DataFileError(f"{exp.file}: fit_buoyancy_offset needs a roll or pitch record")
    names = [f"D{4 + k}" for k in axes] + (["z_B"] if exp.fit_buoyancy_offset else [])
    names += [f"r0[{k}]" for k in yaw]
    names += [f"bias[{k}]" for k in range(len(exp.records))] if exp.fit_gyro_bias else []
    slots = {name: i for i, name in enumerate(names)}

    def model(p: Array) -> tuple[Vehicle, list[Array]]:
        drag = np.array(base.drag, dtype=float)
        drag[[3 + k for k in axes]] = np.exp(p[:len(axes)])
        vehicle = replace(base, drag=drag)
        if exp.fit_buoyancy_offset:
            cb = list(base.center_of_buoyancy)
            cb[2] = float(p[slots["z_B"]])
            vehicle = replace(vehicle, center_of_buoyancy=tuple(cb))
        return vehicle, [simulate_record(vehicle, r, p[slots[f"r0[{k}]"]] if r.axis == 2
                                         else 0.0) + p[slots.get(f"bias[{k}]", -1)] * (
                             exp.fit_gyro_bias)
                         for k, r in enumerate(exp.records)]

    def residual(p: Array) -> Array:
        _, sims = model(p)
        return np.concatenate([s - r.rate for s, r in zip(sims, exp.records, strict=True)])

    start = np.zeros(len(names))
    if exp.fit_buoyancy_offset:
        start[slots["z_B"]] = base.center_of_buoyancy[2]
    for k in yaw:
        start[slots[f"r0[{k}]"]] = float(np.mean(exp.records[k].rate[:3]))
    for i, k in enumerate(axes):
        start[i] = _grid_start(base, [(r, start[slots[f"r0[{j}]"]] if r.axis == 2 else 0.0)
                                      for j, r in enumerate(exp.records) if r.axis == k], k)
    res = least_squares(residual, start, method="lm", diff_step=DIFF_STEP, xtol=1e-10,
                        ftol=1e-10)
    return _summarise(res, names, model, exp.records, len(axes))


def _grid_start(vehicle: Vehicle, records: list[tuple[Record, float]], axis: int) -> float:
    """log D_axis of least squared error on a 13-point grid over four decades (records with
    their starting release rates)."""
    scale = _initial_drag(vehicle, [r for r, _ in records])
    best, best_cost = 0.0, np.inf
    for drag in np.geomspace(scale * 1e-2, scale * 1e2, 13):
        values = np.array(vehicle.drag, dtype=float)
        values[3 + axis] = drag
        trial = replace(vehicle, drag=values)
        cost = sum(float(np.sum((simulate_record(trial, r, rate) - r.rate) ** 2))
                   for r, rate in records)
        if cost < best_cost:
            best, best_cost = float(np.log(drag)), cost
    return best


def _initial_drag(vehicle: Vehicle, records: list[Record]) -> float:
    """A starting D_k that damps the records' largest rate within a third of their length:
    j_k / (max |Ω| T / 3). (A start far off, e.g. the thesis's 4 kg m², stalls the fit.)"""
    inertia = float(vehicle.metric[3 + records[0].axis, 3 + records[0].axis])
    peak = max(float(np.max(np.abs(r.rate))) for r in records)
    length = max(float(r.time[-1] - r.time[0]) for r in records)
    return inertia / (max(peak, 1e-3) * length / 3.0)


def _correlation_factor(residuals: Array, records: tuple[Record, ...]) -> float:
    """Variance inflation for residuals correlated in time: the largest integrated
    autocorrelation time τ = 1 + 2 Σ ρ_k over the records (sum up to the first negative ρ_k).

    A gyro reading whole deg/s leaves a slowly varying rounding error on slow signals (a yaw
    spin-down): fewer independent samples than readings, so the intervals widen by sqrt(τ).
    """
    tau, start = 1.0, 0
    for r in records:
        e = residuals[start:start + r.time.size]
        start += r.time.size
        e = e - e.mean()
        spectrum = np.fft.rfft(e, 2 * e.size)
        acf = np.fft.irfft(spectrum * np.conj(spectrum))[:e.size]
        acf = acf / max(acf[0], 1e-300)
        negative = np.flatnonzero(acf[1:] < 0)
        stop = int(negative[0]) + 1 if negative.size else e.size
        tau = max(tau, 1.0 + 2.0 * float(np.sum(acf[1:stop])))
    return tau


def _summarise(res, names: list[str], model, records: tuple[Record, ...],
               drags: int) -> DecayFit:
    """Values, 1-σ errors and 95 % intervals; drags back from log D (σ_D = D σ_log D, the
    interval exp(log D ± t σ_log D))."""
    n, p = res.fun.size, res.x.size
    dof = max(n - p, 1)
    s2 = float(res.fun @ res.fun) / dof
    cov = s2 * _correlation_factor(res.fun, records) * np.linalg.pinv(res.jac.T @ res.jac)
    sigma = np.sqrt(np.diag(cov))
    half = student_t.ppf(0.975, dof) * sigma
    low, high = res.x - half, res.x + half
    values = res.x.copy()
    values[:drags] = np.exp(res.x[:drags])
    sigma[:drags] *= values[:drags]
    low[:drags], high[:drags] = np.exp(low[:drags]), np.exp(high[:drags])
    _, fitted = model(res.x)
    return DecayFit(names=tuple(names), values=values, sigma=sigma,
                    interval=np.column_stack((low, high)), residual_rms=float(np.sqrt(s2)),
                    records=records, fitted=tuple(fitted))
