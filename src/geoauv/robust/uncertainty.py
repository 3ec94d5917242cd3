"""Uncertainty files: a distribution per vehicle/flight parameter, and the sampled truths.

A file (docs/robust.md) has an optional ``[uncertainty]`` table (``description``) and one
``[parameter."NAME"]`` table per uncertain parameter::

    [parameter."metric.j2"]
    distribution = "normal"   # or "uniform"
    sigma = 1.0               # normal: 1-sigma of x
    # range = [-0.5, 0.5]     # uniform: x in [low, high)
    scale = "log10"           # value = nominal 10^x; "relative": nominal (1 + x);
                              # "absolute": nominal + x (in the parameter's unit)

Sample i of a run with seed S draws from ``numpy.random.default_rng(SeedSequence(S,
spawn_key=(i,)))``, parameters in file order, per-thruster parameters one value per thruster:
the same (S, i) gives the same truth on any worker.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from geoauv.errors import InputError
from geoauv.tomlread import Reader, read_toml
from geoauv.vehicle import GRAVITY, Vehicle

AXES = ("x", "y", "z")
# name -> (unit, lower bound kind): "positive", "nonneg" or "" (any real)
VEHICLE_PARAMETERS = {
    **{f"metric.{n}": ("kg" if n[0] == "m" else "kg m^2", "positive")
       for n in ("m1", "m2", "m3", "j1", "j2", "j3")},
    **{f"drag.D{k}": ("kg/m" if k <= 3 else "kg m^2", "nonneg") for k in range(1, 7)},
    **{f"drag.L{k}": ("kg/s" if k <= 3 else "kg m^2/s", "nonneg") for k in range(1, 7)},
    "mass.weight_N": ("N", "positive"),
    "mass.buoyancy_N": ("N", "positive"),
    **{f"center_of_gravity.{a}": ("m", "") for a in AXES},
    **{f"center_of_buoyancy.{a}": ("m", "") for a in AXES},
}
THRUSTER_PARAMETERS = {
    "thruster.efficiency": ("1", "positive"),  # thrust delivered per thrust commanded
    "thruster.limit_N": ("N", "positive"),  # magnitude of both thrust limits
}
FLIGHT_PARAMETERS = {  # FlightSettings of the sample's flight (geoauv.control.flight)
    "command.latency_s": ("s", "nonneg"),  # the feedback read that late
    "command.jitter_s": ("s", "nonneg"),  # largest random extra delay of a command in its step
    "feedback.position_noise_m": ("m", "nonneg"),  # --feedback truth: sd of the pose read
    "feedback.attitude_noise_deg": ("deg", "nonneg"),
}
SENSOR_PARAMETERS = {  # the truth's onboard sensors (geoauv.sensing.onboard.SensorErrors)
    "sensor.gyro_bias_deg_s": ("deg/s", ""),
    "sensor.gyro_noise_deg_s": ("deg/s", "nonneg"),
    "sensor.accel_noise_counts": ("counts", "nonneg"),
    **{f"sensor.accel_bias_{a}": ("counts", "") for a in AXES},
    "sensor.pressure_noise_pa": ("Pa", "nonneg"),
    "sensor.pressure_bias_pa": ("Pa", ""),
}
PARAMETERS = {**VEHICLE_PARAMETERS, **THRUSTER_PARAMETERS, **FLIGHT_PARAMETERS,
              **SENSOR_PARAMETERS}
SCALES = ("absolute", "relative", "log10")


@dataclass(frozen=True)
class Parameter:
    """One uncertain parameter: x ~ normal(0, sigma) or uniform(low, high), then scaled."""

    name: str
    distribution: str
    spread: tuple[float, ...]  # (sigma,) or (low, high)
    scale: str

    def draw(self, rng: np.random.Generator, size: int) -> np.ndarray:
        if self.distribution == "normal":
            return rng.normal(0.0, self.spread[0], size)
        return rng.uniform(self.spread[0], self.spread[1], size)

    def apply(self, nominal: float, x: float) -> float:
        """The sampled value from the nominal one and the draw x (clipped at its bound)."""
        if self.scale == "absolute":
            value = float(nominal + x)
        elif self.scale == "relative":
            value = float(nominal * (1.0 + x))
        else:
            value = float(nominal * 10.0**x)
        bound = PARAMETERS[self.name][1]
        if bound == "nonneg":
            return max(value, 0.0)
        return value


@dataclass(frozen=True)
class Uncertainty:
    """The parameters of an uncertainty file, in file order."""

    parameters: tuple[Parameter, ...]
    description: str = ""
    source: str = ""

    def columns(self, thrusters: int) -> list[str]:
        """Column names of the sampled values (per-thruster ones as NAME[k], k from 1)."""
        out = []
        for p in self.parameters:
            if p.name in THRUSTER_PARAMETERS:
                out += [f"{p.name}[{k}]" for k in range(1, thrusters + 1)]
            else:
                out.append(p.name)
        return out


def load_uncertainty(path: str | Path) -> Uncertainty:
    """Read and check an uncertainty file; one InputError line per mistake."""
    path = Path(path)
    if not path.is_file():
        raise InputError("no such uncertainty file", field="uncertainty", value=path)
    top = Reader(read_toml(path, InputError), str(path), error=InputError)
    head = top.table("uncertainty") if top.has("uncertainty") else Reader({}, str(path))
    description = head.text("description", "")
    head.finish()
    return Uncertainty(parse_parameters(top.table("parameter")), description, str(path))


def parse_parameters(table: Reader) -> tuple[Parameter, ...]:
    """The ``[parameter."NAME"]`` tables of an uncertainty file or a vehicle file."""
    out = []
    for name in list(table.data):
        if name not in PARAMETERS:
            raise table.fail(name, table.data[name],
                             f"a parameter name, one of {', '.join(PARAMETERS)}")
        entry = table.table(name)
        dist = entry.text("distribution")
        if dist == "normal":
            spread: tuple[float, ...] = (entry.number("sigma", "of x", positive=True),)
        elif dist == "uniform":
            spread = entry.vector("range", 2, "low, high of x")
            if not spread[0] < spread[1]:
                raise entry.fail("range", list(spread), "[low, high] with low < high")
        else:
            raise entry.fail("distribution", dist, "'normal' or 'uniform'")
        scale = entry.text("scale")
        if scale not in SCALES:
            raise entry.fail("scale", scale, f"one of {', '.join(SCALES)}")
        entry.finish()
        param = Parameter(name, dist, spread, scale)
        _check_reach(entry, param)
        out.append(param)
    table.finish()
    return tuple(out)


def _check_reach(entry: Reader, param: Parameter) -> None:
    """A positive quantity must stay positive: refuse spreads that reach 0 (5 sigma)."""
    if PARAMETERS[param.name][1] != "positive" or param.scale == "log10":
        return
    low = -5.0 * param.spread[0] if param.distribution == "normal" else param.spread[0]
    if param.scale == "relative" and low <= -1.0:
        raise entry.fail("scale", param.scale, f"'log10' for {param.name}: a relative spread "
                         f"down to {low:g} reaches zero (a positive quantity)")


def sample_seed(seed: int, index: int) -> np.random.SeedSequence:
    """The seed sequence of sample ``index`` of a run seeded with ``seed``."""
    return np.random.SeedSequence(seed, spawn_key=(index,))


@dataclass(frozen=True)
class Truth:
    """A sampled truth: the vehicle flown (efficiencies and limits in its thrusters) and the
    flight parameters (FLIGHT_PARAMETERS and SENSOR_PARAMETERS by name, and ``seed``)."""

    vehicle: Vehicle
    flight: dict[str, float]
    values: dict[str, float]  # every sampled column


def sample_truth(uncertainty: Uncertainty, nominal: Vehicle, seed: int, index: int,
                 flight_nominal: dict[str, float]) -> Truth:
    """Draw sample ``index``: each parameter of the file applied to the nominal values
    (``flight_nominal``: the flight and sensor parameters' nominal values by name)."""
    rng = np.random.default_rng(sample_seed(seed, index))
    n = len(nominal.thrusters)
    metric = np.array(nominal.metric, dtype=float)
    drag = np.array(nominal.drag, dtype=float)
    linear = np.array(nominal.linear_drag, dtype=float)
    mass = {"mass.weight_N": nominal.weight, "mass.buoyancy_N": nominal.buoyancy}
    cg, cb = np.array(nominal.center_of_gravity), np.array(nominal.center_of_buoyancy)
    efficiency = np.array([t.efficiency for t in nominal.thrusters], dtype=float)
    limits = np.maximum(-nominal.thrust_limits[0], nominal.thrust_limits[1])
    new_limits = limits.copy()
    flight = dict(flight_nominal)
    values: dict[str, float] = {}
    for p in uncertainty.parameters:
        _check_nominal(uncertainty, p, flight)
        draws = p.draw(rng, n if p.name in THRUSTER_PARAMETERS else 1)
        group, _, key = p.name.partition(".")
        if group == "metric":
            k = ("m1", "m2", "m3", "j1", "j2", "j3").index(key)
            metric[k, k] = values[p.name] = p.apply(metric[k, k], draws[0])
        elif group == "drag":
            k = int(key[1]) - 1
            damping = drag if key[0] == "D" else linear
            damping[k] = values[p.name] = p.apply(damping[k], draws[0])
        elif group == "mass":
            mass[p.name] = values[p.name] = p.apply(mass[p.name], draws[0])
        elif group in ("center_of_gravity", "center_of_buoyancy"):
            vec = cg if group == "center_of_gravity" else cb
            vec[AXES.index(key)] = values[p.name] = p.apply(vec[AXES.index(key)], draws[0])
        elif p.name in THRUSTER_PARAMETERS:
            target = efficiency if key == "efficiency" else new_limits
            base = efficiency.copy() if key == "efficiency" else limits
            for k in range(n):
                target[k] = values[f"{p.name}[{k + 1}]"] = p.apply(base[k], draws[k])
        else:
            flight[p.name] = values[p.name] = p.apply(flight.get(p.name, 0.0), draws[0])
    if not np.all(np.linalg.eigvalsh(metric) > 0):
        raise InputError(f"{uncertainty.source}: sample {index}: the sampled metric (diagonal "
                         f"{np.round(np.diag(metric), 6).tolist()}) is not positive definite: "
                         "expected spreads of the 'parameter.metric.*' entries that keep them "
                         "positive (scale = \"log10\" always does)")
    thrusters = _sampled_thrusters(nominal, new_limits / limits, efficiency)
    vehicle = _truth_vehicle(nominal, index, mass, dict(
        metric=metric, drag=drag, linear_drag=linear, thrusters=thrusters,
        center_of_gravity=tuple(float(v) for v in cg),
        center_of_buoyancy=tuple(float(v) for v in cb)))
    return Truth(vehicle, flight, values)


def _check_nominal(uncertainty: Uncertainty, p: Parameter,
                   flight: dict[str, float]) -> None:
    """A relative or log10 spread of a nominal value 0 (no latency, no bias) is refused: it
    would always draw 0."""
    if p.scale == "absolute" or p.name not in flight or flight[p.name] != 0.0:
        return
    raise InputError(f"{uncertainty.source}: field 'parameter.{p.name}.scale' = '{p.scale}': "
                     f"expected 'absolute' (the nominal value is 0; a {p.scale} spread of it "
                     f"is always 0)")


def _sampled_thrusters(nominal: Vehicle, limit_scale: np.ndarray,
                       efficiency: np.ndarray) -> tuple:
    """The nominal thrusters with their limits scaled by ``limit_scale`` and the sampled
    ``efficiency`` (one each)."""
    return tuple(
        replace(t, efficiency=float(e), motor=_scaled_motor(t.motor, s, k))
        for k, (t, s, e) in enumerate(zip(nominal.thrusters, limit_scale, efficiency,
                                          strict=True)))


def _truth_vehicle(nominal: Vehicle, index: int, mass: dict[str, float],
                   sampled: dict[str, object]) -> Vehicle:
    """The nominal vehicle with the sampled weight and buoyancy (N; mass follows the weight:
    W = m g) and the other ``sampled`` fields (Vehicle field -> value)."""
    weight = mass["mass.weight_N"]
    return replace(nominal, name=f"{nominal.name}-sample-{index}",
                   description=f"{nominal.name} sample {index} of a robustness run",
                   mass=weight / GRAVITY if weight != nominal.weight else nominal.mass,
                   weight=weight, buoyancy=mass["mass.buoyancy_N"], path="", **sampled)


def uncertainty_of_vehicle(path: str | Path) -> Uncertainty:
    """The ``[uncertainty]`` table of an identified vehicle file (1-sigma, written by
    `geoauv identify vehicle`) as an uncertainty."""
    from geoauv.vehicle import resolve_vehicle_path

    file = resolve_vehicle_path(path)
    top = Reader(read_toml(file, InputError), str(file), error=InputError)
    if not top.has("uncertainty"):
        raise InputError("the vehicle file has no [uncertainty] table (written by "
                         "`geoauv identify vehicle`)", field="from_identified", value=path)
    return Uncertainty(parse_parameters(top.table("uncertainty")),
                       f"1-sigma of the identified vehicle {file.name}", str(file))


def _scaled_motor(motor, scale: float, k: int):
    """The motor of thruster k with limits and curve scaled (its own copy when scaled)."""
    if scale == 1.0:
        return motor
    return replace(motor, name=f"{motor.name}_{k + 1}", max_thrust=motor.max_thrust * scale,
                   min_thrust=motor.min_thrust * scale,
                   curve_thrust=tuple(v * scale for v in motor.curve_thrust))
