"""The vehicle: mass properties, kinetic-energy metric, drag, restoring forces, thrusters.

A vehicle lives in a TOML file (``docs/vehicle-file.md``); ``Vehicle.load("lauv")`` reads the
shipped Lego AUV of thesis Table 4, ``Vehicle.load(path)`` any other file. Every field is
checked; a mistake raises :class:`~geoauv.errors.VehicleFileError` naming the file, the field,
the value and what was expected.

Frames and units: body axes b1 fore, b2 starboard, b3 keel, origin at the centre of gravity
(the thesis's O_B at C_g); SI units throughout.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from geoauv.errors import VehicleFileError
from geoauv.ranges import Range
from geoauv.tomlread import Reader, read_toml, resolve, shipped_names

Array = NDArray[np.float64]
GRAVITY = 9.80665  # m/s^2, standard gravity
WEIGHT_TOLERANCE = 0.01  # relative mismatch allowed between weight_N and mass_kg * g
CURVE_TOLERANCE = 0.01  # relative mismatch allowed between the thrust limits and the curve
# Valid ranges of the vehicle file's fields (generous: from a toy to a large AUV).
MASS_KG = Range("kg", 0.0, 1e6, open_low=True)
FORCE_N = Range("N", 0.0, 1e8, open_low=True)
BODY_M = Range("m", -100.0, 100.0)  # body axes
SIZE_M = Range("m", 0.0, 100.0, open_low=True)
METRIC_MASS = Range("kg", 0.0, 1e7, open_low=True)
METRIC_INERTIA = Range("kg m^2", 0.0, 1e8, open_low=True)
SMALLEST = {"kg": 1e-3, "kg m^2": 1e-9}  # a gram; a gram at 1 mm: below, a typo or a hazard
MAX_CONDITION = 1e8  # of G: beyond, its inverse amplifies rounding beyond 1e-8 (near-singular)
MAX_THRUSTERS = 16  # thrusters and motor kinds of one vehicle
MAX_CURVE_POINTS = 1000  # of a thrust curve
METRIC_ENTRY = Range("kg, kg m, kg m^2", -1e8, 1e8)
ADDED_MASS = Range("kg", 0.0, 1e7)
ADDED_INERTIA = Range("kg m^2", 0.0, 1e8)
DRAG_LINEAR = Range("kg/m", 0.0, 1e8)
DRAG_ANGULAR = Range("kg m^2", 0.0, 1e8)
DAMPING_LINEAR = Range("kg/s", 0.0, 1e8)  # N s/m
DAMPING_ANGULAR = Range("kg m^2/s", 0.0, 1e8)  # N m s/rad
POWER = Range("NXT power", -100.0, 100.0)
VOLTAGE = Range("V", 0.0, 1e4, open_low=True)
THRUST_N = Range("N", -1e6, 1e6)
DIRECTION = Range("direction in body axes, any length", -1e3, 1e3)
EFFICIENCY = Range("thrust delivered per newton commanded, 1 = nominal", 0.0, 2.0, open_low=True)


@dataclass(frozen=True)
class Motor:
    """A motor type: thrust limits (N) and its thrust curve, power (-100..100) -> N, measured
    at ``voltage`` (V; None when the file states none)."""

    name: str
    kind: str
    max_thrust: float
    min_thrust: float
    estimate: bool
    estimate_source: str
    curve_power: tuple[float, ...]
    curve_thrust: tuple[float, ...]
    voltage: float | None = None


@dataclass(frozen=True)
class Thruster:
    """One thruster: position (m) and unit direction in body axes, and the motor driving it."""

    name: str
    motor: Motor
    port: str
    position: tuple[float, float, float]
    direction: tuple[float, float, float]
    efficiency: float = 1.0  # thrust delivered per newton commanded (a weak motor: < 1)

    @property
    def column(self) -> Array:
        """Generalized force per newton commanded: efficiency [d; r x d] (body frame, N, N m).

        Commands (and the motor's limits and thrust curve) are in nominal newtons; the
        vehicle feels ``efficiency`` times that.
        """
        d = np.array(self.direction)
        return self.efficiency * np.concatenate((d, np.cross(self.position, d)))


@dataclass(frozen=True)
class Vehicle:
    """A submerged rigid body with thrusters (thesis sections 2 and 4.2).

    ``metric`` is G, the 6x6 kinetic-energy metric (rigid body + added mass) in the body basis
    (nu, Omega); ``drag`` the six coefficients D_i of the quadratic drag -D_i |xi_i| xi_i and
    ``linear_drag`` the six L_i of the linear damping -L_i xi_i (zero unless the file gives
    them: the LAUV has none).
    """

    name: str
    description: str
    source: str
    mass: float
    weight: float
    buoyancy: float
    center_of_gravity: tuple[float, float, float]
    center_of_buoyancy: tuple[float, float, float]
    dimensions: tuple[float, float, float]
    metric: Array
    drag: Array
    thrusters: tuple[Thruster, ...]
    path: str = field(default="", compare=False)
    linear_drag: Array = field(default_factory=lambda: _frozen(np.zeros(6)), compare=False)

    @classmethod
    def load(cls, name_or_path: str | Path) -> Vehicle:
        """Load a shipped vehicle by name (``"lauv"``) or a vehicle file by path."""
        path = resolve_vehicle_path(name_or_path)
        return _parse_vehicle(read_toml(path, VehicleFileError), str(path))

    def without_thrusters(self, failed: tuple[int, ...] | list[int]) -> Vehicle:
        """The same vehicle with the thrusters numbered ``failed`` (1-based) lost."""
        from dataclasses import replace

        bad = set(int(k) for k in failed)
        if any(k < 1 or k > len(self.thrusters) for k in bad):
            raise VehicleFileError(f"failed thrusters = {sorted(bad)}: expected thruster "
                                   f"numbers from 1 to {len(self.thrusters)} (vehicle "
                                   f"{self.name})")
        keep = tuple(t for k, t in enumerate(self.thrusters, start=1) if k not in bad)
        if not keep:
            raise VehicleFileError(f"failed thrusters = {sorted(bad)}: expected at most "
                                   f"{len(self.thrusters) - 1} of the {len(self.thrusters)} "
                                   f"thrusters of {self.name} (at least one must be left)")
        return replace(self, thrusters=keep)

    @property
    def net_buoyancy(self) -> float:
        """B - W in N; positive means the vehicle floats up."""
        return self.buoyancy - self.weight

    @property
    def metric_inverse(self) -> Array:
        """G^-1, the map G# from generalized forces to body accelerations."""
        return np.linalg.inv(self.metric)

    @property
    def is_diagonal(self) -> bool:
        """True when G is diagonal (three planes of symmetry, as the thesis assumes)."""
        return bool(np.all(self.metric == np.diag(np.diag(self.metric))))

    @property
    def thruster_matrix(self) -> Array:
        """T, 6 x n: sigma = T u for thruster forces u (N); rows surge..yaw (section 4.2)."""
        return np.column_stack([t.column for t in self.thrusters])

    @property
    def has_linear_drag(self) -> bool:
        """True when some L_i is non-zero (the planner then keeps the s_dot term of sigma)."""
        return bool(np.any(self.linear_drag != 0))

    def terminal_speed(self, axis: int, force: float) -> float:
        """Steady speed (m/s or rad/s) along body axis ``axis`` (0..5) under a constant
        ``force`` (N or N m) on that axis alone: the root of D v^2 + L v = F (eq. 2.4 with the
        linear term), v = 2 F / (L + sqrt(L^2 + 4 D F)); 0 under no force (an axis no
        thruster acts on, e.g. the LAUV's sway); inf when the axis has no damping."""
        d, lin, f = float(self.drag[axis]), float(self.linear_drag[axis]), abs(float(force))
        if f == 0:
            return 0.0
        if d == 0 and lin == 0:
            return float("inf")
        return float(np.sign(force) * 2.0 * f / (lin + np.sqrt(lin * lin + 4.0 * d * f)))

    @property
    def thrust_limits(self) -> tuple[Array, Array]:
        """Per-thruster lower and upper thrust limits (N)."""
        low = np.array([t.motor.min_thrust for t in self.thrusters])
        high = np.array([t.motor.max_thrust for t in self.thrusters])
        return low, high


def load_referenced(ref: str, folder: str | Path) -> Vehicle:
    """A vehicle named inside another file: a ``.toml`` path relative to that file's folder,
    else a shipped name (missions, decay experiments, identification projects)."""
    return Vehicle.load(Path(folder) / ref if ref.endswith(".toml") else ref)


def available_vehicles() -> list[str]:
    """Names of the vehicle files shipped with geoauv."""
    return shipped_names("vehicles")


def resolve_vehicle_path(name_or_path: str | Path) -> Path:
    """The file behind a vehicle name or path; unknown names list the shipped ones."""
    return resolve(name_or_path, "vehicles", "vehicle", VehicleFileError)


def _parse_vehicle(data: dict, file: str) -> Vehicle:
    top = Reader(data, file)
    head, mass_t, metric_t, drag_t = (top.table(k) for k in ("vehicle", "mass", "metric", "drag"))
    motors = _parse_motors(top.table("motor"))
    thrusters = _parse_thrusters(top, motors, file)
    top.get("uncertainty", None)  # identified 1-sigma values, read by geoauv.robust
    top.get("sensors", None)  # the vehicle's sensor errors, read by geoauv.sensing.onboard
    mass = _at_least(mass_t, "mass_kg", mass_t.number("mass_kg", "kg", rng=MASS_KG), "kg")
    weight = mass_t.number("weight_N", "N", rng=FORCE_N)
    if abs(weight - mass * GRAVITY) > WEIGHT_TOLERANCE * weight:
        raise VehicleFileError(
            f"{file}: field 'mass.weight_N' = {weight}: expected mass_kg * g = "
            f"{mass * GRAVITY:.3f} N within 1 %"
        )
    vehicle = Vehicle(
        name=_name(head, "name"),
        description=head.text("description", ""),
        source=head.text("source", ""),
        mass=mass,
        weight=weight,
        buoyancy=mass_t.number("buoyancy_N", "N", rng=FORCE_N),
        center_of_gravity=mass_t.vector("center_of_gravity_m", 3, "m", rng=BODY_M),
        center_of_buoyancy=mass_t.vector("center_of_buoyancy_m", 3, "m", rng=BODY_M),
        dimensions=mass_t.vector("dimensions_m", 3, "m", rng=SIZE_M),
        metric=_parse_metric(metric_t, file, mass),
        drag=np.array(
            drag_t.vector("translational_kg_per_m", 3, "", rng=DRAG_LINEAR)
            + drag_t.vector("rotational_kg_m2", 3, "", rng=DRAG_ANGULAR)
        ),
        thrusters=thrusters,
        path=file,
        linear_drag=_frozen(np.array(
            _optional_vector(drag_t, "linear_translational_kg_per_s", DAMPING_LINEAR)
            + _optional_vector(drag_t, "linear_rotational_kg_m2_per_s", DAMPING_ANGULAR))),
    )
    for reader in (top, head, mass_t, metric_t, drag_t):
        reader.finish()
    for array in (vehicle.metric, vehicle.drag):
        array.flags.writeable = False
    return vehicle


def _optional_vector(table: Reader, key: str, rng: Range) -> tuple[float, ...]:
    """Three numbers of ``key``, zeros when the table has none (the field is marked known)."""
    if not table.has(key):
        table.get(key, None)
        return (0.0, 0.0, 0.0)
    return table.vector(key, 3, "", rng=rng)


def _frozen(array: Array) -> Array:
    """``array``, read-only (a vehicle's arrays are shared by every flight of it)."""
    array.flags.writeable = False
    return array


def _parse_metric(table: Reader, file: str, mass: float) -> Array:
    """G from the diagonal (translational_kg, rotational_kg_m2), a full matrix, or derived
    from mass_kg: m_i = mass_kg + added_mass_kg_i, j_i = rigid_inertia_kg_m2_i +
    added_inertia_kg_m2_i (thesis Table 4: rigid body plus added mass). A given G whose
    translational entries are below mass_kg (a negative added mass) is refused: the file's
    mass and metric disagree."""
    if table.has("added_mass_kg"):
        added = table.vector("added_mass_kg", 3, "", rng=ADDED_MASS)
        rigid = table.vector("rigid_inertia_kg_m2", 3, "", rng=METRIC_INERTIA)
        added_j = table.vector("added_inertia_kg_m2", 3, "", rng=ADDED_INERTIA)
        for key in ("translational_kg", "rotational_kg_m2", "matrix"):
            if table.has(key):
                raise table.fail(key, table.get(key), "no given metric beside added_mass_kg "
                                 "(the metric is derived from mass_kg and the added masses)")
        return np.diag([mass + a for a in added] + [r + a for r, a in zip(rigid, added_j,
                                                                         strict=True)])
    metric = _given_metric(table, file)
    low = np.diag(metric)[:3]
    if np.any(low < mass * (1 - WEIGHT_TOLERANCE)):
        key = "matrix" if table.has("matrix") else "translational_kg"
        raise table.fail(key, [float(v) for v in low], f"m1, m2, m3 >= mass_kg = {mass:g} kg "
                         "(rigid body + added mass: the file's mass and metric disagree; give "
                         "added_mass_kg instead to derive the metric from mass_kg)")
    return metric


def _given_metric(table: Reader, file: str) -> Array:
    """G as the file gives it: the diagonal or the full matrix."""
    if table.has("matrix"):
        rows = table.get("matrix")
        shaped = isinstance(rows, list) and len(rows) == 6
        if not (shaped and all(isinstance(r, list) for r in rows)):
            raise table.fail("matrix", rows, "6 rows of 6 numbers (kg, kg m, kg m^2)")
        sub = Reader({str(i): r for i, r in enumerate(rows)}, file, "metric.matrix.row")
        metric = np.array([sub.vector(str(i), 6, "", rng=METRIC_ENTRY) for i in range(6)])
        if not np.allclose(metric, metric.T, rtol=0, atol=1e-12 * np.abs(metric).max()):
            raise table.fail("matrix", rows, "a symmetric matrix")
        if np.linalg.eigvalsh(metric).min() <= 0:
            raise table.fail("matrix", rows, "a positive-definite matrix")
        _check_condition(table, "matrix", rows, metric)
        return metric
    translational = _at_least(table, "translational_kg",
                              table.vector("translational_kg", 3, "", rng=METRIC_MASS), "kg")
    rotational = _at_least(table, "rotational_kg_m2",
                           table.vector("rotational_kg_m2", 3, "", rng=METRIC_INERTIA),
                           "kg m^2")
    metric = np.diag(translational + rotational)
    _check_condition(table, "rotational_kg_m2", list(rotational), metric)
    return metric


def _at_least(table: Reader, key: str, value, unit: str):
    """``value`` (a number or a tuple) when every part is at least SMALLEST[unit]."""
    parts = value if isinstance(value, tuple) else (value,)
    if min(parts) < SMALLEST[unit]:
        shown = list(value) if isinstance(value, tuple) else value
        raise table.fail(key, shown, f"{'values' if len(parts) > 1 else 'a value'} of at "
                         f"least {SMALLEST[unit]:g} {unit}")
    return value


def _check_condition(table: Reader, key: str, value: object, metric: Array) -> None:
    """G well conditioned: largest over smallest eigenvalue at most MAX_CONDITION (a nearly
    singular G makes the accelerations G^-1 sigma meaningless and the integration stiff)."""
    eigenvalues = np.linalg.eigvalsh(metric)
    condition = float(eigenvalues.max() / eigenvalues.min())
    if condition > MAX_CONDITION:
        raise table.fail(key, value, f"a metric G whose condition number (largest over "
                         f"smallest eigenvalue) is at most {MAX_CONDITION:g}; it is "
                         f"{condition:.3g} (nearly singular)")


def _parse_motors(table: Reader) -> dict[str, Motor]:
    motors = {}
    if len(table.data) > MAX_THRUSTERS:
        raise table.error(f"{len(table.data)} [motor.*] tables: expected at most "
                          f"{MAX_THRUSTERS}", source=table.file)
    for name in table.data:
        if not name.strip():
            raise table.fail(name, name, "a motor table with a name, e.g. [motor.xl]")
        m = table.table(name)
        power = m.vector("thrust_curve_power", None, "", rng=POWER)
        thrust = m.vector("thrust_curve_N", None, "", rng=THRUST_N)
        motor = Motor(
            name=name,
            kind=m.text("kind", ""),
            max_thrust=m.number("max_thrust_N", "", rng=Range("N", 0.0, THRUST_N.high, True)),
            min_thrust=m.number("min_thrust_N", "", rng=THRUST_N),
            estimate=m.flag("estimate", False),
            estimate_source=m.text("estimate_source", ""),
            curve_power=power,
            curve_thrust=thrust,
            voltage=m.number("voltage_V", "", default=None, rng=VOLTAGE),
        )
        _check_curve(m, motor)
        m.finish()
        motors[name] = motor
    return motors


def _check_curve(m: Reader, motor: Motor) -> None:
    if motor.min_thrust >= 0:
        raise m.fail("min_thrust_N", motor.min_thrust, "a negative number (N, reverse thrust)")
    if (len(motor.curve_power) != len(motor.curve_thrust) or len(motor.curve_power) < 2
            or len(motor.curve_power) > MAX_CURVE_POINTS):
        raise m.fail("thrust_curve_N", list(motor.curve_thrust)[:8],
                     f"as many values as thrust_curve_power, 2 to {MAX_CURVE_POINTS}")
    if any(b <= a for a, b in zip(motor.curve_power, motor.curve_power[1:], strict=False)):
        raise m.fail("thrust_curve_power", list(motor.curve_power), "strictly increasing powers")
    if any(b < a for a, b in zip(motor.curve_thrust, motor.curve_thrust[1:], strict=False)):
        raise m.fail("thrust_curve_N", list(motor.curve_thrust), "non-decreasing thrusts")
    for key, limit, end in (("max_thrust_N", motor.max_thrust, motor.curve_thrust[-1]),
                            ("min_thrust_N", motor.min_thrust, motor.curve_thrust[0])):
        if abs(limit - end) > CURVE_TOLERANCE * abs(limit):
            raise m.fail(key, limit, f"the thrust curve's end value {end:g} N within 1 % "
                         "(the limit is what the motor gives at full power)")


def _parse_thrusters(top: Reader, motors: dict[str, Motor], file: str) -> tuple[Thruster, ...]:
    entries = top.get("thruster")
    if not isinstance(entries, list) or not entries or len(entries) > MAX_THRUSTERS:
        shown = f"{len(entries)} tables" if isinstance(entries, list) and entries else entries
        raise top.fail("thruster", shown, f"1 to {MAX_THRUSTERS} [[thruster]] tables")
    thrusters = []
    for k, entry in enumerate(entries, start=1):
        if not isinstance(entry, dict):
            raise top.fail("thruster", entry, "[[thruster]] tables")
        t = Reader(entry, file, f"thruster[{k}].")
        motor_name = t.text("motor")
        if motor_name not in motors:
            raise t.fail("motor", motor_name, f"one of the [motor.*] tables: {sorted(motors)}")
        direction = np.array(t.vector("direction", 3, "", rng=DIRECTION))
        norm = float(np.linalg.norm(direction))
        if norm < 1e-9:
            raise t.fail("direction", direction.tolist(), "a non-zero direction")
        thrusters.append(
            Thruster(
                name=_name(t, "name", f"thruster{k}"),
                motor=motors[motor_name],
                port=t.text("port", ""),
                position=t.vector("position_m", 3, "", rng=BODY_M),
                direction=tuple(float(x) for x in direction / norm),
                efficiency=_efficiency(t),
            )
        )
        t.finish()
    _check_thruster_set(top, thrusters)
    return tuple(thrusters)


def _check_thruster_set(top: Reader, thrusters: list[Thruster]) -> None:
    """Names are unique and the thrusters drive min(3, n) independent directions."""
    seen: dict[str, int] = {}
    for k, t in enumerate(thrusters, start=1):
        if t.name in seen:
            raise top.fail(f"thruster[{k}].name", t.name,
                           f"a name not used before (thruster[{seen[t.name]}] has it)")
        seen[t.name] = k
    matrix = np.column_stack([t.column for t in thrusters])
    rank, want = int(np.linalg.matrix_rank(matrix)), min(3, len(thrusters))
    if rank < want:
        raise top.fail("thruster", f"{len(thrusters)} thrusters of rank {rank}",
                       f"thrusters that drive at least {want} independent directions "
                       "(rank of the thruster matrix [d; r x d]); some are parallel and "
                       "in line")


def _name(table: Reader, key: str, default: object = ...) -> str:
    """A name: text that is not blank."""
    value = table.text(key, default)
    if not value.strip():
        raise table.fail(key, value, "a non-empty name")
    return value


def _efficiency(t: Reader) -> float:
    """The thruster's ``efficiency`` (thrust delivered per newton commanded); 1.0 when absent."""
    return t.number("efficiency", "", default=1.0, rng=EFFICIENCY)


def vehicle_document(vehicle: Vehicle) -> dict:
    """The vehicle file's tables as plain data, every number at full precision, for
    :func:`geoauv.tomlwrite.dumps` (read back by :meth:`Vehicle.load`: the same vehicle).

    The metric is written as its diagonal (translational_kg, rotational_kg_m2) where it is
    diagonal, else as the full 6x6 matrix.
    """
    g = np.asarray(vehicle.metric, dtype=float)
    metric = ({"translational_kg": np.diag(g)[:3], "rotational_kg_m2": np.diag(g)[3:]}
              if np.array_equal(g, np.diag(np.diag(g))) else {"matrix": g})
    motors = {}
    for t in vehicle.thrusters:
        m = t.motor
        motors.setdefault(m.name, {
            "kind": m.kind, "max_thrust_N": m.max_thrust, "min_thrust_N": m.min_thrust,
            "estimate": m.estimate, "estimate_source": m.estimate_source,
            "thrust_curve_power": list(m.curve_power), "thrust_curve_N": list(m.curve_thrust)})
        if m.voltage is not None:
            motors[m.name]["voltage_V"] = m.voltage
    thrusters = []
    for t in vehicle.thrusters:
        table = {"name": t.name, "motor": t.motor.name, "port": t.port,
                 "position_m": list(t.position), "direction": list(t.direction)}
        if t.efficiency != 1.0:
            table["efficiency"] = t.efficiency
        thrusters.append(table)
    return {
        "vehicle": {"name": vehicle.name, "description": vehicle.description,
                    "source": vehicle.source},
        "mass": {"mass_kg": vehicle.mass, "weight_N": vehicle.weight,
                 "buoyancy_N": vehicle.buoyancy,
                 "center_of_gravity_m": list(vehicle.center_of_gravity),
                 "center_of_buoyancy_m": list(vehicle.center_of_buoyancy),
                 "dimensions_m": list(vehicle.dimensions)},
        "metric": metric,
        "drag": _drag_document(vehicle),
        "motor": motors,
        "thruster": thrusters,
    }


def _drag_document(vehicle: Vehicle) -> dict:
    """The [drag] table: quadratic drags, and the linear damping where there is some."""
    table = {"translational_kg_per_m": vehicle.drag[:3], "rotational_kg_m2": vehicle.drag[3:]}
    if vehicle.has_linear_drag:
        table["linear_translational_kg_per_s"] = vehicle.linear_drag[:3]
        table["linear_rotational_kg_m2_per_s"] = vehicle.linear_drag[3:]
    return table
