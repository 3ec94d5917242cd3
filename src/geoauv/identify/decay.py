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
import io
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares
from scipy.stats import t as student_t

from geoauv import se3
from geoauv.errors import DataFileError, GeoauvError
from geoauv.identify.checks import FAIL, PASS, SKIP, Check, noise_floor, runs_z, time_step_check
from geoauv.ranges import Range
from geoauv.readers import MAX_CSV_BYTES, read_text
from geoauv.simulate import integrate, relative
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
    noise: float = float("nan")  # rad/s, 1-σ of the gyro (still samples or given); nan: unknown
    noise_source: str = "unknown"
    time_check: Check | None = None  # the time stamps of the whole record, before release too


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
    checks: tuple[Check, ...] = ()
    start: str = ""  # how the fit was started (global stage)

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
    noise, source = _noise(r, rate, before)
    r.finish()
    name = f"{axis} ({csv_name})"
    return Record(name=name, axis=k, release_angle=float(angle), time=time[after],
                  rate=rate[after] - bias, bias=float(bias), noise=noise, noise_source=source,
                  time_check=time_step_check(time, name))


def _noise(r: Reader, rate: Array, before: Array) -> tuple[float, str]:
    """The gyro's 1-σ noise (rad/s): ``noise_deg_s`` if given, else the spread of the still
    samples before release (at least MIN_SAMPLES; never below the reading resolution/√12)."""
    if r.has("noise_deg_s"):
        return float(np.radians(r.number("noise_deg_s", "deg/s", positive=True))), "given"
    if before.sum() < MIN_SAMPLES:
        return float("nan"), "unknown"
    still = float(np.std(rate[before], ddof=1))
    return max(still, noise_floor(rate)), f"{int(before.sum())} still samples"


def read_gyro_csv(path: Path, where: str) -> tuple[Array, Array]:
    """Columns time_s, rate_deg_s (header required) -> times (s) and rates (rad/s)."""
    if not path.is_file():
        raise DataFileError(f"{where}: {path}: no such data file")
    handle = io.StringIO(read_text(path, MAX_CSV_BYTES, "CSV gyro record", DataFileError),
                         newline="")
    lines = [(n, text) for n, text in enumerate(handle, start=1)
             if text.strip() and not text.startswith("#")]
    rows = [(n, row) for (n, _), row in zip(lines, csv.reader(t for _, t in lines),
                                            strict=True)]
    if not rows or [c.strip() for c in rows[0][1][:2]] != list(GYRO_COLUMNS):
        line, got = (rows[0][0], ",".join(rows[0][1])) if rows else (1, "an empty file")
        raise DataFileError(f"{path}: line {line}: header {got!r}: expected "
                            f"{','.join(GYRO_COLUMNS)}")
    values, numbers = [], []
    for line, row in rows[1:]:
        if len(row) < 2:
            raise DataFileError(f"{path}: line {line}: {','.join(row)!r}: expected two "
                                "numbers (time_s, rate_deg_s)")
        values.append([_gyro_cell(path, line, name, text)
                       for name, text in zip(GYRO_COLUMNS, row, strict=False)])
        numbers.append(line)
    data = np.array(values, dtype=float).reshape(-1, 2)
    steps = np.flatnonzero(np.diff(data[:, 0]) <= 0)
    if steps.size:
        raise DataFileError(f"{path}: line {numbers[steps[0] + 1]}: time_s = "
                            f"{data[steps[0] + 1, 0]:g}: expected a time after the line "
                            f"before's ({data[steps[0], 0]:g} s)")
    return data[:, 0], np.radians(data[:, 1])


GYRO_COLUMNS = ("time_s", "rate_deg_s")
# What a gyro record can hold: a day of samples; rates a MEMS or fibre gyro can measure (the
# HiTechnic reads +-360 deg/s): beyond, the fit's start values leave their bounds.
GYRO_RANGES = {"time_s": Range("s", -86400.0, 86400.0),
               "rate_deg_s": Range("deg/s, a gyro's measuring range", -1e4, 1e4)}


def _gyro_cell(path: Path, line: int, name: str, text: str) -> float:
    """One finite number of a gyro CSV inside its column's range; the error names the file
    line and the column."""
    try:
        value = float(text)
    except ValueError:
        value = None
    if value is None or not np.isfinite(value):
        raise DataFileError(f"{path}: line {line}: {name} = {text.strip()!r}: expected a "
                            f"finite number ({'s' if name == 'time_s' else 'deg/s'})")
    if not GYRO_RANGES[name].ok(value):
        raise DataFileError(f"{path}: line {line}: {name} = {text.strip()!r}: expected "
                            f"{GYRO_RANGES[name].expected()}")
    return value


def ballasted(vehicle: Vehicle) -> Vehicle:
    """The vehicle trimmed neutral for the experiment: lead of B − W at its centre of gravity
    (weight = buoyancy, mass and translational metric grow by (B − W)/g; couple unchanged)."""
    extra = max(vehicle.net_buoyancy, 0.0) / GRAVITY
    metric = np.array(vehicle.metric, dtype=float)
    metric[[0, 1, 2], [0, 1, 2]] += extra
    return replace(vehicle, mass=vehicle.mass + extra, weight=max(vehicle.weight,
                                                                  vehicle.buoyancy),
                   metric=metric)


def simulate_record(vehicle: Vehicle, record: Record, release_rate: float = 0.0,
                    rtol: float = FIT_RTOL) -> Array:
    """Model body rate Ω_axis (rad/s) at the record's times, from release at rest (roll,
    pitch) or spinning at ``release_rate`` (yaw)."""
    euler = np.zeros(3)
    if record.axis < 2:
        euler[record.axis] = record.release_angle
    y0 = np.zeros(13)
    y0[2] = 2.0  # depth (m): no free surface in the model, any depth is the same
    y0[3:7] = se3.euler_to_quat(euler)
    y0[10 + record.axis] = release_rate
    result = integrate(vehicle, lambda t: (0.0,) * 6, y0, (0.0, float(record.time[-1])),
                       record.time, relative(rtol))
    return result.body_velocity[:, 3 + record.axis]


def fit_decay(exp: DecayExperiment) -> DecayFit:
    """Least-squares fit of the rotational drags (and z_B, yaw release rates, gyro biases),
    followed by the fit's self-checks (``DecayFit.checks``).

    The drags are fitted as log D (positive, scale-free). The start comes from a global stage
    (``_global_start``): a grid over z_B (when fitted) and, for each z_B, over four decades of
    each drag, on a coarse simulation; the best grid point starts a bounded trust-region fit
    (``least_squares``, method "trf"). The yaw release rates start from the first samples, the
    biases from zero beyond the pre-release estimate.
    """
    base = ballasted(exp.vehicle) if exp.neutral_ballast else exp.vehicle
    axes = sorted({r.axis for r in exp.records})
    yaw = [k for k, r in enumerate(exp.records) if r.axis == 2]
    if exp.fit_buoyancy_offset and not any(r.axis < 2 for r in exp.records):
        raise DataFileError(f"{exp.file}: field 'experiment.fit_buoyancy_offset' = true: "
                            "expected a roll or pitch record beside it (or false)")
    names = [f"D{4 + k}" for k in axes] + (["z_B"] if exp.fit_buoyancy_offset else [])
    names += [f"r0[{k}]" for k in yaw]
    names += [f"bias[{k}]" for k in range(len(exp.records))] if exp.fit_gyro_bias else []
    slots = {name: i for i, name in enumerate(names)}

    def model(p: Array) -> tuple[Vehicle, list[Array]]:
        vehicle = _with(base, axes, p[:len(axes)],
                        float(p[slots["z_B"]]) if exp.fit_buoyancy_offset else None)
        return vehicle, [simulate_record(vehicle, r, p[slots[f"r0[{k}]"]] if r.axis == 2
                                         else 0.0) + p[slots.get(f"bias[{k}]", -1)] * (
                             exp.fit_gyro_bias)
                         for k, r in enumerate(exp.records)]

    def residual(p: Array) -> Array:
        _, sims = model(p)
        return np.concatenate([s - r.rate for s, r in zip(sims, exp.records, strict=True)])

    rates = {k: float(np.mean(exp.records[k].rate[:3])) for k in yaw}
    start, low, high, how = _global_start(base, exp, axes, rates)
    start = np.concatenate((start, [rates[k] for k in yaw], np.zeros(len(names) - len(start)
                                                                      - len(yaw))))
    low = np.concatenate((low, [min(0.0, 3 * rates[k]) - 0.5 for k in yaw]))
    high = np.concatenate((high, [max(0.0, 3 * rates[k]) + 0.5 for k in yaw]))
    if exp.fit_gyro_bias:
        span = np.array([max(5.0 * r.noise, np.radians(2.0)) if np.isfinite(r.noise)
                         else np.radians(5.0) for r in exp.records])
        low, high = np.concatenate((low, -span)), np.concatenate((high, span))
    res = least_squares(residual, start, bounds=(low, high), method="trf", x_scale="jac",
                        diff_step=DIFF_STEP, xtol=1e-10, ftol=1e-10)
    fit = _summarise(res, names, model, exp.records, len(axes))
    checks = _fit_checks(fit, res, low, high, len(axes))
    return replace(fit, checks=tuple(checks), start=how)


def _with(base: Vehicle, axes: list[int], log_drag: Array, z_b: float | None) -> Vehicle:
    """The model vehicle with the rotational drags exp(log_drag) on ``axes`` (and z_B)."""
    drag = np.array(base.drag, dtype=float)
    drag[[3 + k for k in axes]] = np.exp(log_drag)
    vehicle = replace(base, drag=drag)
    if z_b is not None:
        cb = list(base.center_of_buoyancy)
        cb[2] = z_b
        vehicle = replace(vehicle, center_of_buoyancy=tuple(cb))
    return vehicle


def _global_start(base: Vehicle, exp: DecayExperiment, axes: list[int],
                  rates: dict[int, float]) -> tuple[Array, Array, Array, str]:
    """Start and bounds of (log D per axis, z_B) from a grid search, and how it was found.

    Each drag is searched over 13 values spanning four decades around ``_initial_drag``; with
    ``fit_buoyancy_offset``, this is repeated for every z_B of a grid from the CB 40 mm above
    the CG to the CG (and the file's value), on the first GLOBAL_SECONDS of each record with a
    loose integrator, and the z_B of least total cost wins. The bounds are two more decades
    either side for the drags and ±max(dimensions) for z_B.
    """
    records = [(r, rates.get(k, 0.0)) for k, r in enumerate(exp.records)]
    scales = {k: _initial_drag(base, [r for r, _ in records if r.axis == k]) for k in axes}
    z_grid = [None]
    if exp.fit_buoyancy_offset:
        z_grid = sorted(set(np.round(np.linspace(-0.04, 0.0, 11), 6)) |
                        {float(base.center_of_buoyancy[2])})
    righting = [k for k in axes if k < 2 and exp.fit_buoyancy_offset]
    best = (np.inf, {}, None)
    for z_b in z_grid:
        trial = base if z_b is None else _with(base, [], np.zeros(0), z_b)
        found = {k: _grid_start(trial, [(_head(r), rate) for r, rate in records if r.axis == k],
                                k, scales[k], coarse=True) for k in righting}
        cost = sum(c for _, c in found.values())
        if cost < best[0]:
            best = (cost, found, z_b)
    _, found, z_b = best
    for k in axes:
        if k not in found:
            found[k] = _grid_start(base, [(r, rate) for r, rate in records if r.axis == k], k,
                                   scales[k])
    logs = [found[k][0] for k in axes]
    centre = np.log([scales[k] for k in axes])
    start, low, high = np.array(logs), centre - np.log(1e4), centre + np.log(1e4)
    how = "drag grid of 13 over 4 decades per axis"
    if z_b is not None:
        reach = max(base.dimensions)
        start, low, high = np.append(start, z_b), np.append(low, -reach), np.append(high, reach)
        how += (f", z_B grid of {len(z_grid)} from -40 to 0 mm (best {1e3 * z_b + 0.0:.1f} mm; the "
                f"model vehicle's {1e3 * base.center_of_buoyancy[2] + 0.0:.1f} mm among them)")
    return start, low, high, how


GLOBAL_SECONDS = 5.0  # s of each record the z_B grid stage simulates


def _head(record: Record) -> Record:
    """The first GLOBAL_SECONDS of a record, every second sample (the global stage)."""
    keep = record.time <= record.time[0] + GLOBAL_SECONDS
    return replace(record, time=record.time[keep][::2], rate=record.rate[keep][::2])


def _grid_start(vehicle: Vehicle, records: list[tuple[Record, float]], axis: int,
                scale: float, coarse: bool = False) -> tuple[float, float]:
    """(log D_axis, cost) of least squared error on a 13-point grid over four decades around
    ``scale`` (records with their starting release rates)."""
    best, best_cost = 0.0, np.inf
    for drag in np.geomspace(scale * 1e-2, scale * 1e2, 13):
        values = np.array(vehicle.drag, dtype=float)
        values[3 + axis] = drag
        trial = replace(vehicle, drag=values)
        cost = sum(float(np.sum((simulate_record(trial, r, rate, 1e-6 if coarse else FIT_RTOL)
                                 - r.rate) ** 2)) for r, rate in records)
        if cost < best_cost:
            best, best_cost = float(np.log(drag)), cost
    return best, best_cost


def _initial_drag(vehicle: Vehicle, records: list[Record]) -> float:
    """A starting D_k that damps the records' largest rate within a third of their length:
    j_k / (max |Ω| T / 3). (A start far off, e.g. the thesis's 4 kg m², stalls the fit.)"""
    inertia = float(vehicle.metric[3 + records[0].axis, 3 + records[0].axis])
    peak = max(float(np.max(np.abs(r.rate))) for r in records)
    length = max(float(r.time[-1] - r.time[0]) for r in records)
    return inertia / (max(peak, 1e-3) * length / 3.0)


NOISE_RATIO = 1.5  # residual rms above 1.5 x the gyro noise: the model misses the data
RUNS_Z = -4.0  # runs-test z below this: residuals systematic, not noise
RUNS_SPACING = 0.2  # s between the residuals tested: a gyro's rounding error on a slow signal
# stays correlated over a few tenths of a second (the yaw example: z = -17 on every sample,
# -0.5 at 0.2 s)
SIGNAL_RATIO = 10.0  # a record must vary by 10 x its noise to carry a decay
DRAG_SPAN = 4.0  # a 95 % interval wider than a factor 4: the drag is not determined


def _fit_checks(fit: DecayFit, res, low: Array, high: Array, drags: int) -> list[Check]:
    """Every record's time stamps, noise, runs and signal; every parameter's bounds and
    interval."""
    out = []
    for r, model in zip(fit.records, fit.fitted, strict=True):
        if r.time_check is not None:
            out.append(r.time_check)
        out += _record_checks(r, model)
    for k, name in enumerate(fit.names):
        if res.active_mask[k] != 0 or min(res.x[k] - low[k], high[k] - res.x[k]) < 1e-6 * (
                high[k] - low[k]):
            bound = low[k] if res.x[k] - low[k] < high[k] - res.x[k] else high[k]
            shown = np.exp(bound) if k < drags else bound
            out.append(Check("bounds", name, FAIL, f"at the bound {shown:.4g} of the search: "
                             "the data do not hold it"))
        else:
            out.append(Check("bounds", name, PASS, "inside the search bounds"))
    for k, name in enumerate(fit.names[:drags]):
        lo, hi = fit.interval[k]
        span = hi / lo
        status = FAIL if span > DRAG_SPAN or not np.isfinite(span) else PASS
        out.append(Check("interval", name, status,
                         f"95 % [{lo:.4g}, {hi:.4g}] (log scale, positive), a factor {span:.3g}"
                         + (f" > {DRAG_SPAN:g}: not determined by the data" if status == FAIL
                            else "")))
    if "z_B" in fit.names:
        lo, hi = fit.interval[fit.names.index("z_B")]
        status = FAIL if hi >= 0 else PASS
        out.append(Check("interval", "z_B", status, f"95 % [{1e3 * lo:.3g}, {1e3 * hi:.3g}] mm"
                         + (": includes a centre of buoyancy at or below the CG, which could "
                            "not right the vehicle" if status == FAIL else " (CB above CG)")))
    return out


def _record_checks(r: Record, model: Array) -> list[Check]:
    """Signal, residual noise and runs of one record against its fitted model rate."""
    e = r.rate - model
    if not np.isfinite(r.noise):
        return [Check(c, r.name, SKIP, "no still samples before release and no noise_deg_s: "
                      "noise unknown") for c in ("signal", "noise")]
    window = min(10, r.rate.size)
    smooth = np.convolve(r.rate, np.ones(window) / window, mode="valid")
    variation = float(np.ptp(smooth))
    out = [Check("signal", r.name, FAIL if variation < SIGNAL_RATIO * r.noise else PASS,
                 f"the measured rate varies by {np.degrees(variation):.3g} deg/s "
                 f"({variation / r.noise:.3g} x the noise {np.degrees(r.noise):.3g} deg/s"
                 + (f" < {SIGNAL_RATIO:g}: no decay signal in this record)"
                    if variation < SIGNAL_RATIO * r.noise else ")"))]
    rms = float(np.sqrt(np.mean(e * e)))
    ratio = rms / r.noise
    out.append(Check("noise", r.name, FAIL if ratio > NOISE_RATIO else PASS,
                     f"residual rms {np.degrees(rms):.3g} deg/s = {ratio:.3g} x the noise "
                     f"{np.degrees(r.noise):.3g} deg/s ({r.noise_source})"
                     + (f" > {NOISE_RATIO:g}: the model does not explain the record"
                        if ratio > NOISE_RATIO else "")))
    period = float(np.median(np.diff(r.time)))
    runs, expected, z = runs_z(e[::max(1, int(round(RUNS_SPACING / period)))])
    out.append(Check("runs", r.name, FAIL if z < RUNS_Z else PASS,
                     f"{runs} runs of residual sign {RUNS_SPACING:g} s apart, {expected:.0f} "
                     f"expected for noise, z = "
                     f"{z:.3g}" + (f" < {RUNS_Z:g}: systematic misfit" if z < RUNS_Z else "")))
    return out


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
