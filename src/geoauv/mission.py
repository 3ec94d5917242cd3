"""Missions: a start configuration and an ordered list of kinematic motions (docs/missions.md).

A mission file (TOML) names the vehicle, the start pose (metres, degrees zyx) and the
segments; each segment is a decoupling field with its amount, a duration and a rest-to-rest
reparameterization. The vehicle is at rest between segments (thesis section 3.1). Built-in
missions (the thesis's three, section 4.2) ship as ``geoauv/missions/*.toml``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from geoauv import se3
from geoauv.control.lqr import Weights
from geoauv.decoupling import check_field, thruster_inputs
from geoauv.errors import InputError, MissionFileError, PlanError, attributed
from geoauv.feasibility import direction_name
from geoauv.motion import KinematicMotion, PiecewiseProfile, Plan, Profile, profile
from geoauv.obstacles import SURFACE, SURFACE_ONLY, Obstacles, parse_obstacles
from geoauv.ranges import DURATION_S, POSITION_M, Range
from geoauv.tomlread import Reader, read_toml, resolve, shipped_names
from geoauv.tomlwrite import Commented, dumps
from geoauv.vehicle import Vehicle, load_referenced

Array = NDArray[np.float64]
MOTIONS = ("surge", "sway", "heave", "roll", "pitch", "yaw")
HOLD = "hold"  # motion = "hold": stay at rest where the previous segment ended, duration_s
MAX_SEGMENTS = 1000
START_EULER = Range("deg, roll pitch yaw", -360.0, 360.0)
AMOUNT = Range("m or deg", -1e4, 1e4)
THRUSTER_NUMBER = Range("thruster numbers, 1-based", 1.0, 1000.0, whole=True)
TWIST = Range("m and rad, surge..yaw", -1e4, 1e4)


@dataclass(frozen=True)
class Segment:
    """One kinematic motion: the displacement twist (m, rad), its duration (s), its profile."""

    name: str
    twist: Array
    duration: float
    profile: Profile | PiecewiseProfile


@dataclass(frozen=True)
class Mission:
    """A start pose and the segments flown from it, at rest in between."""

    name: str
    description: str
    vehicle: str
    start_position: Array
    start_euler: Array  # rad
    segments: tuple[Segment, ...]
    path: str = ""
    failed_thrusters: tuple[int, ...] = ()
    obstacles: Obstacles = SURFACE_ONLY
    control_weights: Weights | None = None  # the [control] table's LQR scales

    @property
    def duration(self) -> float:
        """The whole mission's time (s): its segments' durations added."""
        return float(sum(seg.duration for seg in self.segments))

    @property
    def start_pose(self) -> Array:
        return se3.pose_matrix(self.start_position, se3.euler_to_matrix(self.start_euler))

    def plan(self) -> Plan:
        """The concatenated kinematic motions, each starting where the last one ended."""
        motions, pose = [], self.start_pose
        for seg in self.segments:
            motion = KinematicMotion(seg.name, seg.twist, pose, seg.duration, seg.profile)
            motions.append(motion)
            pose = motion.end
        return Plan(tuple(motions))

    def load_vehicle(self) -> Vehicle:
        """The mission's vehicle: a shipped name, or a file relative to the mission file."""
        where = self.path or f"mission {self.name}"
        with attributed(f"{where}: field 'mission.vehicle'"):
            vehicle = load_referenced(self.vehicle, Path(self.path).parent if self.path else ".")
        if self.failed_thrusters:
            with attributed(f"{where}: field 'mission.failed_thrusters'"):
                return vehicle.without_thrusters(self.failed_thrusters)
        return vehicle

    def to_toml(self) -> str:
        """The mission as a mission file (twists written exactly, in m and rad)."""
        return dumps(self.document())

    def document(self) -> dict:
        """The mission file's tables as plain data (:func:`geoauv.tomlwrite.dumps` writes it)."""
        head: dict = {"name": self.name, "description": self.description,
                      "vehicle": self.vehicle}
        if self.failed_thrusters:
            head["failed_thrusters"] = [int(k) for k in self.failed_thrusters]
        if SURFACE not in self.obstacles.items:
            head["surface"] = False
        if self.obstacles.clearance:
            head["clearance_m"] = self.obstacles.clearance
        doc: dict = {"mission": head,
                     "start": {"position_m": self.start_position,
                               "euler_deg": np.degrees(self.start_euler)},
                     "segment": [_segment_table(seg) for seg in self.segments]}
        obstacles = [_obstacle_table(o) for o in self.obstacles.items if o is not SURFACE]
        if obstacles:
            doc["obstacle"] = obstacles
        if self.control_weights is not None:  # the [control] table, every field written
            doc["control"] = {name: getattr(self.control_weights, name)
                              for name in Weights.FIELDS}
        return doc


def _segment_table(seg: Segment) -> dict:
    motion = ({"motion": HOLD} if not np.any(seg.twist) else
              {"twist": Commented(seg.twist, "m and rad, surge..yaw")})
    table = {"name": seg.name, **motion,
             "duration_s": seg.duration, "reparameterization": _profile_spec(seg.profile)}
    if isinstance(seg.profile, PiecewiseProfile):
        table["profile_breaks"] = seg.profile.breaks
        table["profile_coefficients"] = seg.profile.coefficients
    return table


def _obstacle_table(o) -> dict:
    shape = ({"min_m": o.low, "max_m": o.high} if o.kind == "box" else
             {"normal": o.normal, "offset_m": o.offset})
    return {"name": o.name, "kind": o.kind, **shape}


def _control_weights(top: Reader) -> Weights | None:
    """[control] position_m, attitude_deg, ...: the LQR's Bryson scales (docs/control.md);
    fields left out keep their defaults."""
    if not top.has("control"):
        return None
    table = top.table("control")
    default = Weights()
    values = {name: table.number(name, "Bryson scale", positive=True,
                                 default=getattr(default, name)) for name in Weights.FIELDS}
    table.finish()
    return Weights(**values)


def _profile_spec(prof: Profile | PiecewiseProfile) -> str:
    if isinstance(prof, PiecewiseProfile):
        return "piecewise"
    return prof.expression if prof.name == "custom" else prof.name


def builtin_missions() -> list[str]:
    """Names of the missions shipped with geoauv (the thesis's three)."""
    return shipped_names("missions")


def load_mission(name_or_path: str | Path) -> Mission:
    """Read and validate a mission file (or a built-in mission by name)."""
    path = resolve(name_or_path, "missions", "mission", MissionFileError)
    return parse_mission(read_toml(path, MissionFileError), str(path))


def parse_mission(data: dict, file: str) -> Mission:
    top = Reader(data, file, error=MissionFileError)
    head, start = top.table("mission"), top.table("start")
    default_profile = head.text("reparameterization", "cubic")
    entries = top.get("segment")
    if not isinstance(entries, list) or not 1 <= len(entries) <= MAX_SEGMENTS:
        raise top.fail("segment", entries if not isinstance(entries, list) else
                       f"{len(entries)} tables", f"1 to {MAX_SEGMENTS} [[segment]] tables")
    segments = tuple(_parse_segment(Reader(e, file, f"segment[{k}].", MissionFileError)
                                    if isinstance(e, dict) else None, default_profile, k,
                                    file)
                     for k, e in enumerate(entries, start=1))
    mission = Mission(
        name=head.text("name"),
        description=head.text("description", ""),
        vehicle=head.text("vehicle", "lauv"),
        start_position=_start_position(start),
        start_euler=np.radians(start.vector("euler_deg", 3, "", rng=START_EULER)),
        segments=segments,
        path=file,
        failed_thrusters=_failed(head),
        obstacles=parse_obstacles(top, head),
        control_weights=_control_weights(top),
    )
    for reader in (top, head, start):
        reader.finish()
    return mission


def _start_position(start: Reader) -> Array:
    """The start position (m, inertial, z down): below the surface, where the model holds."""
    position = np.array(start.vector("position_m", 3, "", rng=POSITION_M))
    if position[2] < 0:
        raise start.fail("position_m", position.tolist(),
                         "a start below the surface, z >= 0 (z points down; the model has "
                         "no free surface)")
    return position


def _failed(head: Reader) -> tuple[int, ...]:
    """[mission] failed_thrusters = [5, ...]: thrusters (1-based) the mission flies without."""
    if not head.has("failed_thrusters"):
        return ()
    values = head.vector("failed_thrusters", None, "", rng=THRUSTER_NUMBER)
    return tuple(int(v) for v in values)


def _parse_segment(seg: Reader | None, default_profile: str, k: int, file: str) -> Segment:
    if seg is None:
        raise MissionFileError(f"field 'segment[{k}]' is not a table: expected a "
                               "[[segment]] table", source=file)
    twist = _segment_twist(seg)
    duration = seg.number("duration_s", "", rng=DURATION_S)
    spec = seg.text("reparameterization", default_profile)
    try:
        prof = _piecewise(seg) if spec == "piecewise" else profile(spec)
    except InputError as exc:
        raise seg.fail("reparameterization", spec, f"cubic, quintic, piecewise (with "
                       f"profile_breaks and profile_coefficients) or a formula in u ({exc})"
                       ) from None
    hold = seg.get("motion", None) == HOLD
    name = seg.text("name", "hold" if hold else describe_twist(twist))
    seg.finish()
    if not np.any(twist) and not hold:
        raise seg.fail("motion", twist.tolist(), 'a non-zero motion (or motion = "hold")')
    return Segment(name, twist, duration, prof)


def _piecewise(seg: Reader) -> PiecewiseProfile:
    """reparameterization = "piecewise": p(u) from profile_breaks (u from 0 to 1) and
    profile_coefficients (one row per interval, highest power first), as the planner writes
    its time-optimal profiles."""
    breaks = seg.vector("profile_breaks", None, "u from 0 to 1, increasing")
    rows = seg.get("profile_coefficients")
    if not isinstance(rows, list) or not all(
            isinstance(r, list) and r and all(isinstance(v, int | float)
                                              and not isinstance(v, bool) for v in r)
            for r in rows) or len({len(r) for r in rows}) != 1:
        raise seg.fail("profile_coefficients", rows, "a list of equally long lists of numbers")
    return PiecewiseProfile(breaks, rows)


def _segment_twist(seg: Reader) -> Array:
    """The displacement twist from motion = "surge" + amount, motion = {surge = 1, ...}
    (m, deg) or twist = [6 numbers] (m, rad)."""
    given = [key for key in ("motion", "twist") if seg.has(key)]
    if len(given) != 1:
        raise MissionFileError(f"{seg.file}: {seg.prefix.rstrip('.')}: has "
                               f"{' and '.join(repr(k) for k in given) or 'neither'}: expected "
                               "exactly one of 'motion' (with 'amount') or 'twist'")
    if given[0] == "twist":
        return np.array(seg.vector("twist", 6, "", rng=TWIST))
    motion = seg.get("motion")
    if motion == HOLD:
        return np.zeros(6)
    if isinstance(motion, str):
        amounts = {motion: seg.number("amount", "", rng=AMOUNT)}
    elif isinstance(motion, dict):
        amounts = motion
    else:
        raise seg.fail("motion", motion, f"a motion name ({', '.join(MOTIONS)}), "
                       f"\"{HOLD}\" or a table")
    twist = np.zeros(6)
    for name, amount in amounts.items():
        if name not in MOTIONS:
            raise seg.fail("motion", name, f"one of {', '.join(MOTIONS)}")
        if not AMOUNT.ok(amount):
            raise seg.fail(f"motion.{name}", amount, AMOUNT.expected())
        k = MOTIONS.index(name)
        twist[k] = amount if k < 3 else np.radians(amount)
    return twist


def describe_twist(twist: Array) -> str:
    """'surge 1 m + pitch -45 deg': a readable name for a displacement twist."""
    parts = [f"{MOTIONS[k]} {v:g} m" if k < 3 else f"{MOTIONS[k]} {np.degrees(v):g} deg"
             for k, v in enumerate(twist) if v]
    return " + ".join(parts)


def check_decoupling(mission: Mission, vehicle: Vehicle) -> None:
    """Every segment's field must be decoupling for the vehicle's thrusters, else PlanError."""
    inputs = thruster_inputs(vehicle)
    for k, seg in enumerate(mission.segments, start=1):
        if not np.any(seg.twist):
            continue  # a hold: at rest, only the restoring force to hold (realizability)
        result = check_field(inputs, seg.twist)
        where = f"segment {k} '{seg.name}'"
        hint = f"choose a field from `geoauv dvf --thrusters --vehicle {vehicle.name}`"
        if not result.in_span:
            off = inputs.outside(seg.twist)
            raise PlanError(f"{where}: the field has a part along {direction_name(off)} that the "
                            f"thrusters of {vehicle.name} cannot drive; {hint}")
        if not result.decoupling:
            raise PlanError(
                f"{where}: the field is not decoupling: nabla~_V V has "
                f"{np.abs(result.outside_component).max():.3g} along "
                f"{direction_name(result.outside_component)}, which the thrusters cannot "
                f"produce; {hint}")
