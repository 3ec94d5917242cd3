"""A planner that finds the path by itself: start to goal by concatenated kinematic motions.

The vehicle is at rest at the start and at the goal. The plan is built from the motions that
are decoupling for the thrusters that remain (``geoauv dvf --thrusters``). Candidate routes
(:data:`TRANSLATIONS`) share one frame: roll to 0, pitch to 0, translate, yaw to the goal's
heading, pitch to the goal's pitch, roll to the goal's roll; they differ in how they translate:

* ``turn-surge-heave``: yaw towards the goal, surge the horizontal distance, heave the depth;
* ``heave-turn-surge``: the depth first;
* ``line``: yaw towards the goal, then surge and heave at once (one combined motion, no stop
  between them), when that field is decoupling;
* ``aim``: pitch to aim at the goal, surge the straight line, level out (the only way to
  change depth without heave);
* ``back-surge-heave`` and ``back-line``: as ``turn-surge-heave`` and ``line``, stern first
  (turn the stern towards the goal, surge backwards): the shorter turn when the goal lies
  behind.

With box obstacles, ``turn-surge-heave`` is also tried at a transit depth just over or under
each box, and through waypoints beside each box (its corners, grown by the vehicle's reach):
around it sideways, with yaw and surge.

Each motion of each candidate is timed (the time-optimal profile of :mod:`geoauv.topp`, or the
exact shortest duration of a quintic or cubic, :func:`geoauv.feasibility.shortest_duration`),
keeping a share ``margin`` of every thrust limit free. A motion whose attitudes cannot be held
(gravity and buoyancy outside the thrusters' range, or beyond their limits) rules its route
out: what may change, roll included, follows from what the vehicle can hold. The fastest
candidate is taken; or, with the energy objective, its motions get the durations that minimise
the integral of the squared thruster forces for a given total time. A goal that cannot be
reached (or held) is explained, with the nearest goal that can.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize

from geoauv import se3
from geoauv.allocation import Allocator
from geoauv.decoupling import check_field, thruster_inputs
from geoauv.dynamics import restoring_force
from geoauv.errors import InputError, PlanError
from geoauv.feasibility import direction_name, duration_floor, shortest_duration
from geoauv.mission import MOTIONS, Mission, Segment, describe_twist
from geoauv.motion import (
    PROFILES,
    QUINTIC,
    KinematicMotion,
    MotionForce,
    PiecewiseProfile,
    Plan,
    Profile,
)
from geoauv.obstacles import (
    SURFACE_ONLY,
    Obstacles,
    first_collision,
    pose_collision,
)
from geoauv.options import PROFILE_CHOICES  # noqa: F401 (re-exported: the choices)
from geoauv.topp import time_optimal
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]
EPS_POSITION = 1e-9  # m: displacements below this are not flown
EPS_ANGLE = 1e-9  # rad
DURATION_PAD = 1.0 + 1e-6  # on the exact shortest durations: round-off at the binding limit
TRANSLATIONS = ("turn-surge-heave", "heave-turn-surge", "line", "aim", "back-surge-heave",
                "back-line")


class Unreachable(PlanError):
    """The goal cannot be reached or held with the thrusters that remain."""

    def __init__(self, reason: str, nearest: tuple[Array, Array] | None) -> None:
        self.reason, self.nearest = reason, nearest
        text = f"goal unreachable: {reason}"
        if nearest is not None:
            pos, eul = nearest
            text += (f"; the nearest goal that can be reached is "
                     f"{','.join(f'{v:.6g}' for v in pos)},"
                     f"{','.join(f'{v:.6g}' for v in np.degrees(eul))} (position m, Euler "
                     "angles deg)")
        super().__init__(text)


def available_motions(vehicle: Vehicle, failed: tuple[int, ...] = ()) -> set[str]:
    """The pure motions (surge..yaw) that are decoupling both ways for the thrusters left."""
    inputs = thruster_inputs(vehicle, failed)
    out = set()
    for k, name in enumerate(MOTIONS):
        result = check_field(inputs, np.eye(6)[k])
        if result.decoupling and result.reverse_decoupling:
            out.add(name)
    return out


def hold_problem(vehicle: Vehicle, allocator: Allocator, rot: Array) -> str | None:
    """Why the attitude ``rot`` cannot be held at rest, or None if it can."""
    sigma = -restoring_force(vehicle, rot)
    outside = allocator.residual(sigma)
    if np.linalg.norm(outside) > 1e-9 * (1 + np.linalg.norm(sigma)):
        return (f"gravity and buoyancy push {np.abs(outside).max():.3g} N along "
                f"{direction_name(outside)}, which no remaining thruster can")
    u, ok = allocator.bounded(sigma)
    if not ok:
        ratio = np.maximum(u / allocator.high, u / allocator.low)
        k = int(np.argmax(ratio))
        return (f"holding it against gravity and buoyancy needs {u[k]:.3f} N from thruster "
                f"{allocator.names[k]}, beyond its limit "
                f"{allocator.high[k] if u[k] > 0 else allocator.low[k]:g} N")
    return None


def _holdable_near(vehicle: Vehicle, allocator: Allocator, euler: Array) -> Array | None:
    """The first holdable attitude among: roll 0; roll and pitch 0 (same heading)."""
    for candidate in (np.array([0.0, euler[1], euler[2]]), np.array([0.0, 0.0, euler[2]])):
        if hold_problem(vehicle, allocator, se3.euler_to_matrix(candidate)) is None:
            return candidate
    return None


def _wrap(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


@dataclass
class _Builder:
    """Walks the pose along the chosen motions and records them."""

    available: set[str]
    decoupling: Callable[[Array], bool]
    position: Array
    euler: Array  # current attitude (roll, pitch, yaw), rad
    twists: list[Array]

    def move(self, motion: str, amount: float, why: str) -> None:
        """A pure motion (one of MOTIONS) by ``amount`` (m or rad)."""
        if abs(amount) <= (EPS_POSITION if MOTIONS.index(motion) < 3 else EPS_ANGLE):
            return
        if motion not in self.available:
            raise _Missing(motion, why)
        twist = np.zeros(6)
        twist[MOTIONS.index(motion)] = amount
        self._append(twist)

    def move_combined(self, twist: Array, why: str) -> None:
        """A combined motion (several coordinates at once, no stop between them)."""
        if not self.decoupling(twist):
            raise _Missing(describe_twist(twist), why)
        self._append(twist)

    def _append(self, twist: Array) -> None:
        self.twists.append(twist)
        pose = se3.pose_matrix(self.position, se3.euler_to_matrix(self.euler)) @ se3.exp(twist)
        self.position = pose[:3, 3]
        self.euler = se3.matrix_to_euler(pose[:3, :3])


class _Missing(Exception):
    def __init__(self, motion: str, why: str) -> None:
        super().__init__(motion, why)
        self.motion, self.why = motion, why


def _translate(b: _Builder, goal_pos: Array, way: str) -> None:
    """Move the position to ``goal_pos`` by one of TRANSLATIONS (see the module docstring)."""
    d = np.asarray(goal_pos, float) - b.position
    horizontal, depth = float(np.hypot(d[0], d[1])), float(d[2])
    if horizontal <= EPS_POSITION:
        _vertical(b, depth)
        return
    if way == "heave-turn-surge":
        b.move("heave", depth, "to change depth")
        depth = 0.0
    sign = -1.0 if way.startswith("back-") else 1.0  # stern first: surge backwards
    way = {"back-surge-heave": "turn-surge-heave", "back-line": "line"}.get(way, way)
    b.move("yaw", _wrap(np.arctan2(d[1], d[0]) + (sign < 0) * np.pi - b.euler[2]),
           "to turn towards the goal" + (" (stern first)" if sign < 0 else ""))
    if way == "line" and abs(depth) > EPS_POSITION:
        b.move_combined(np.array([sign * horizontal, 0.0, depth, 0.0, 0.0, 0.0]),
                        "to go straight to the goal")
    elif way == "aim" or ("heave" not in b.available and abs(depth) > EPS_POSITION):
        aim = sign * float(np.arctan2(-depth, horizontal))
        b.move("pitch", aim, "to aim at the goal")
        b.move("surge", sign * float(np.hypot(horizontal, depth)), "to reach the goal")
        b.move("pitch", -aim, "to level out after the climb or dive")
    else:
        b.move("surge", sign * horizontal, "to cover the horizontal distance")
        b.move("heave", depth, "to change depth")


def _vertical(b: _Builder, depth: float) -> None:
    if abs(depth) <= EPS_POSITION:
        return
    if "heave" in b.available:
        b.move("heave", depth, "to change depth")
        return
    aim = -np.sign(depth) * np.pi / 2
    b.move("pitch", aim, "to point up or down (no heave)")
    b.move("surge", abs(depth), "to change depth")
    b.move("pitch", -aim, "to level out")


def route(available: set[str], start: tuple[Array, Array], goal: tuple[Array, Array],
          way: str = TRANSLATIONS[0],
          decoupling: Callable[[Array], bool] = lambda _: False,
          transit: float | None = None, via: tuple[Array, ...] = ()) -> list[Array]:
    """The displacement twists of one candidate route; raises _Missing.

    Roll to 0 (if rolled); pitch to 0; translate (``way``; with a ``transit`` depth: heave to
    it, cross at that depth, heave to the goal's depth; with ``via`` waypoints (x, y, m):
    to each in turn at the current depth, then to the goal); yaw to the goal's heading; pitch
    to the goal's pitch; roll to the goal's roll. With roll 0 the pitch and yaw motions change
    only their own Euler angle, and a body roll motion changes only the roll, so the route
    ends at the goal; whether each attitude on the way can be held is not decided here but by
    the time scaling (:class:`_Timer`).
    """
    (start_pos, start_euler), (goal_pos, goal_euler) = start, goal
    b = _Builder(available, decoupling, np.array(start_pos, float),
                 np.array(start_euler, float), [])
    b.move("roll", -b.euler[0], "to level the roll before the route")
    b.move("pitch", -b.euler[1], "to level out before turning")
    if transit is not None:
        b.move("heave", transit - b.position[2], "to go over or under an obstacle")
        _translate(b, np.r_[goal_pos[:2], transit], way)
        b.move("heave", goal_pos[2] - b.position[2], "to the goal's depth after the obstacle")
    for point in via:
        _translate(b, np.r_[point, b.position[2]], way)
    _translate(b, goal_pos, way)
    b.move("yaw", _wrap(goal_euler[2] - b.euler[2]), "to turn to the goal's heading")
    b.move("pitch", _wrap(goal_euler[1] - b.euler[1]), "to take the goal's pitch")
    b.move("roll", _wrap(goal_euler[0] - b.euler[0]), "to take the goal's roll")
    return b.twists


def nearest_goal(available: set[str], start_pos: Array, start_euler: Array, goal_pos: Array,
                 goal_euler: Array) -> tuple[Array, Array]:
    """The goal with every coordinate the missing motions cannot change taken from the start
    (roll kept without roll, horizontal position and heading kept without surge or yaw, depth
    kept without heave and surge, pitch kept without pitch)."""
    pos, eul = np.array(goal_pos, float), np.array(goal_euler, float)
    if "roll" not in available:
        eul[0] = start_euler[0]
    if not {"surge", "yaw"} <= available:
        pos[:2] = start_pos[:2]
        eul[2] = start_euler[2]
    if "heave" not in available and not {"surge", "pitch"} <= available:
        pos[2] = start_pos[2]
    if "pitch" not in available:
        eul[1] = start_euler[1]
    return pos, eul


@dataclass(frozen=True)
class Timed:
    """One motion timed: its profile, its duration (s), and why it cannot be flown (or "")."""

    profile: Profile | PiecewiseProfile
    duration: float
    problem: str = ""


@dataclass
class _Timer:
    """Times motions for one vehicle with one profile and margin (cached: sigma depends only on
    the twist and the start's down axis, not on position or heading)."""

    vehicle: Vehicle
    profile: str
    margin: float
    allocator: Allocator = field(init=False)
    cache: dict = field(default_factory=dict)
    floors: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.allocator = Allocator(self.vehicle)

    @staticmethod
    def _key(motion: KinematicMotion) -> tuple:
        return tuple(np.round(motion.twist, 12)), tuple(np.round(motion.start[2, :3], 12))

    def __call__(self, motion: KinematicMotion) -> Timed:
        key = self._key(motion)
        if key not in self.cache:
            self.cache[key] = self._time(motion)
        return self.cache[key]

    def _time(self, motion: KinematicMotion) -> Timed:
        force = MotionForce(self.vehicle, motion)
        pushes = force.restoring(np.linspace(0.0, 1.0, 41))
        outside = self.allocator.residual(pushes.T).T
        worst = int(np.argmax(np.linalg.norm(outside, axis=1)))
        if np.linalg.norm(outside[worst]) > 1e-9 * (1 + np.linalg.norm(pushes[worst])):
            return Timed(QUINTIC, 0.0, f"on the way gravity and buoyancy push "
                         f"{np.abs(outside[worst]).max():.3g} N along "
                         f"{direction_name(outside[worst])}, which no remaining thruster can")
        if self.profile == "time-optimal":
            best = time_optimal(self.vehicle, motion, self.margin, allocator=self.allocator)
            if best is not None:
                return Timed(best[0], best[1] * DURATION_PAD)
        else:
            prof = PROFILES[self.profile]
            shortest = shortest_duration(self.vehicle, motion.with_profile(prof), self.margin,
                                         allocator=self.allocator)
            if shortest is not None:
                return Timed(prof, shortest * DURATION_PAD)
        return Timed(QUINTIC, 0.0, "holding the attitudes on the way exceeds the thrust "
                     f"limits{self._kept()} at any speed")

    def floor(self, motion: KinematicMotion) -> float:
        """The exact duration if already timed, else a lower bound on it (0 if none)."""
        key = self._key(motion)
        if key in self.cache:
            return self.cache[key].duration
        if key not in self.floors:
            self.floors[key] = duration_floor(self.vehicle, motion, self.margin, self.allocator)
        return self.floors[key]

    def _kept(self) -> str:
        return f" less the margin {self.margin:g}" if self.margin else ""


@dataclass(frozen=True)
class PlannedRoute:
    """The planner's answer: a mission, the time of the same route at fixed durations, the
    shortest duration of each motion with the chosen profile and with the quintic."""

    mission: Mission
    available: set[str]
    lost: tuple[int, ...]
    fixed_duration_total: float
    shortest: list[float]
    smooth: list[float]
    profile: str
    margin: float
    candidates: int
    planning_s: float

    @property
    def total(self) -> float:
        return self.mission.duration

    def __str__(self) -> str:
        lost = f", without thrusters {','.join(map(str, self.lost))}" if self.lost else ""
        lines = [f"plan of {len(self.mission.segments)} motion(s) for "
                 f"{self.mission.vehicle}{lost}: {self.total:.2f} s ({self.profile}, thrust "
                 f"margin {self.margin:g}; best of {self.candidates} route(s), planned in "
                 f"{1e3 * self.planning_s:.0f} ms)"]
        lines += [f"  {s.name:<32} {s.duration:7.2f} s" for s in self.mission.segments]
        return "\n".join(lines)


@dataclass(frozen=True)
class RouteSettings:
    """How :func:`plan_route` plans, and how the mission it writes is named.

    ``failed``: indices of the thrusters lost. ``objective``: "time" or "energy" (with
    ``total_time``, s, the whole plan's duration; default the fastest's). ``profile``:
    "time-optimal" (default for the time objective), "quintic" (default for the energy
    objective) or "cubic". ``fixed_duration``: s a segment of the fixed-duration plan the
    report compares with. ``margin``: the share of every thrust limit kept free for feedback.
    ``translations``: the candidate routes searched (default: all). ``obstacles``: kept clear
    of (default: the surface); routes over, under and around boxes are tried too. ``name``
    and ``vehicle_ref``: the written mission's name and how it names the vehicle (a shipped
    name or an absolute path).
    """

    failed: tuple[int, ...] = ()
    objective: str = "time"
    total_time: float | None = None
    fixed_duration: float = 30.0
    profile: str | None = None
    margin: float = 0.0
    translations: tuple[str, ...] = TRANSLATIONS
    obstacles: Obstacles = SURFACE_ONLY
    name: str = "plan"
    vehicle_ref: str = "lauv"


def plan_route(vehicle: Vehicle, start: tuple[ArrayLike, ArrayLike],
               goal: tuple[ArrayLike, ArrayLike],
               settings: RouteSettings = RouteSettings()) -> PlannedRoute:
    """Plan from rest at ``start`` to rest at ``goal`` ((position m, Euler rad) each), as
    ``settings`` say (:class:`RouteSettings`)."""
    failed, objective, margin = settings.failed, settings.objective, settings.margin
    obstacles = settings.obstacles
    began = time.perf_counter()
    profile = settings.profile or ("time-optimal" if objective == "time" else "quintic")
    if profile not in PROFILE_CHOICES:
        raise InputError(f"expected one of {', '.join(PROFILE_CHOICES)}", field="profile",
                         value=profile)
    if not 0.0 <= margin < 1.0:
        raise InputError("expected a share of each limit in [0, 1)", field="margin",
                         value=margin)
    start_pos, start_eul = (np.asarray(v, dtype=float) for v in start)
    goal_pos, goal_eul = (np.asarray(v, dtype=float) for v in goal)
    reduced = vehicle.without_thrusters(failed)
    timer = _Timer(reduced, profile, margin)
    available = available_motions(vehicle, failed)
    _check_holdable(reduced, timer.allocator, available, (start_pos, start_eul),
                    (goal_pos, goal_eul))
    start_pose = se3.pose_matrix(start_pos, se3.euler_to_matrix(start_eul))
    for what, pos, eul in (("start", start_pos, start_eul), ("goal", goal_pos, goal_eul)):
        hit = pose_collision(se3.pose_matrix(pos, se3.euler_to_matrix(eul)),
                             vehicle.dimensions, obstacles)
        if hit:
            raise Unreachable(f"the {what} is within {obstacles.clearance:g} m of obstacle "
                              f"{hit.describe()}", None)
    routes = _candidates(vehicle, failed, available, (start_pos, start_eul),
                         (goal_pos, goal_eul), settings.translations,
                         _transits(vehicle, obstacles),
                         _detours(vehicle, obstacles))
    motions, timed = _fastest_clear([_motions(t, start_pose) for t in routes], timer,
                                    vehicle, obstacles)
    if objective == "energy":
        durations = energy_durations(reduced, [m.with_profile(t.profile).with_duration(1.0)
                                               for m, t in zip(motions, timed, strict=True)],
                                     [t.duration for t in timed], settings.total_time,
                                     timer.allocator)
    else:
        durations = [t.duration for t in timed]
    mission = Mission(
        name=settings.name, description=f"planned by geoauv plan ({objective}, {profile} "
        f"profiles, thrust margin {margin:g})", vehicle=settings.vehicle_ref,
        start_position=start_pos, start_euler=start_eul,
        segments=tuple(Segment(m.name, m.twist, d, t.profile)
                       for m, t, d in zip(motions, timed, durations, strict=True)),
        failed_thrusters=tuple(failed), obstacles=obstacles)
    smooth = [shortest_duration(reduced, m.with_profile(QUINTIC), margin,
                                allocator=timer.allocator) or 0.0 for m in motions]
    return PlannedRoute(mission, available, tuple(failed),
                        settings.fixed_duration * len(motions),
                        [t.duration for t in timed], smooth, profile, margin, len(routes),
                        time.perf_counter() - began)


def _check_holdable(vehicle: Vehicle, allocator: Allocator, available: set[str],
                    start: tuple[Array, Array], goal: tuple[Array, Array]) -> None:
    """Start and goal attitudes can be held at rest; the nearest goal offered is one that can
    be both held and reached with the ``available`` motions."""
    for what, eul in (("start", start[1]), ("goal", goal[1])):
        problem = hold_problem(vehicle, allocator, se3.euler_to_matrix(eul))
        if problem:
            nearest = None
            if what == "goal":
                held = _holdable_near(vehicle, allocator, eul)
                if held is not None:
                    nearest = nearest_goal(available, *start, goal[0], held)
                    if hold_problem(vehicle, allocator, se3.euler_to_matrix(nearest[1])):
                        nearest = None
            raise Unreachable(f"the {what} attitude cannot be held at rest: {problem}", nearest)


def _candidates(vehicle: Vehicle, failed: tuple[int, ...], available: set[str],
                start: tuple[Array, Array], goal: tuple[Array, Array],
                translations: tuple[str, ...], transits: list[float],
                detours: list[tuple[Array, ...]]) -> list[list[Array]]:
    """The candidate routes (one per translation, then the first translation at each
    ``transits`` depth and through each of the ``detours`` waypoints; duplicates dropped);
    Unreachable with the explanation of the first that fails when none can be built."""
    (start_pos, start_eul), (goal_pos, goal_eul) = start, goal
    inputs = thruster_inputs(vehicle, failed)

    def decoupling(twist: Array) -> bool:
        result = check_field(inputs, twist)
        return result.decoupling

    routes, missing = [], None
    tries = ([(way, None, ()) for way in translations]
             + [(translations[0], z, ()) for z in transits]
             + [(translations[0], None, points) for points in detours])
    for way, transit, via in tries:
        try:
            twists = route(available, start, goal, way, decoupling, transit, via)
        except _Missing as exc:
            missing = missing or exc
            continue
        if not any(len(r) == len(twists) and np.allclose(r, twists, atol=0) for r in routes):
            routes.append(twists)
    if routes and not routes[0]:
        raise PlanError(f"goal {goal_pos.tolist()} m, {np.degrees(goal_eul).tolist()} deg "
                        "is the start: expected a goal that differs from the start")
    if not routes:
        lost = f" (lost thrusters {','.join(map(str, failed))})" if failed else ""
        have = ", ".join(m for m in MOTIONS if m in available) or "none"
        reason = (f"it needs a {missing.motion} motion {missing.why}, which is not decoupling "
                  f"for the remaining thrusters{lost}; decoupling pure motions: {have}")
        near = nearest_goal(available, start_pos, start_eul, goal_pos, goal_eul)
        if np.allclose(near[0], start_pos) and np.allclose(near[1], start_eul):
            raise Unreachable(reason + "; nothing of this goal can be reached", None)
        raise Unreachable(reason, near)
    return routes


def _reach(vehicle: Vehicle, obstacles: Obstacles) -> float:
    """Distance (m) from the centre beyond which no attitude of the vehicle's box comes
    within the clearance: its half diagonal plus the clearance (and 1 mm)."""
    return 0.5 * float(np.linalg.norm(vehicle.dimensions)) + obstacles.clearance + 1e-3


def _transits(vehicle: Vehicle, obstacles: Obstacles) -> list[float]:
    """Depths (m) at which a level vehicle passes just over or under each box obstacle."""
    reach = _reach(vehicle, obstacles)
    out = []
    for o in obstacles.items:
        if o.kind == "box":
            out += [float(o.low[2]) - reach, float(o.high[2]) + reach]
    return out


def _detours(vehicle: Vehicle, obstacles: Obstacles) -> list[tuple[Array, ...]]:
    """Horizontal waypoints (x, y, m) that pass each box obstacle sideways (yaw and surge at
    the current depth): each corner of the box's footprint grown by the reach, and each two
    corners of one side in either order (along that side, the reach away from it)."""
    reach = _reach(vehicle, obstacles)
    out: list[tuple[Array, ...]] = []
    for o in obstacles.items:
        if o.kind != "box":
            continue
        low, high = o.low[:2] - reach, o.high[:2] + reach
        corners = {(i, j): np.array([(low, high)[i][0], (low, high)[j][1]])
                   for i in (0, 1) for j in (0, 1)}
        out += [(c,) for c in corners.values()]
        out += [(corners[a], corners[b]) for a in corners for b in corners
                if sum(x != y for x, y in zip(a, b, strict=True)) == 1]
    return out


def _fastest_clear(candidates: list[list[KinematicMotion]], timer: _Timer, vehicle: Vehicle,
                   obstacles: Obstacles) -> tuple[list, list[Timed]]:
    """The fastest candidate that can be flown and keeps its clearance (branch and bound:
    candidates in the order of their lower bounds, :func:`geoauv.feasibility.duration_floor`
    summed, each dropped as soon as its timed motions plus the bounds of the rest reach the
    best so far: the same answer as timing them all).
    Unreachable when none is left: the first motion that cannot be flown, or, when every
    flyable candidate meets an obstacle, what is in the way of the fastest."""
    best, best_total, problems, hit_first = None, np.inf, {}, (np.inf, None)
    floors = [[timer.floor(m) for m in motions] for motions in candidates]
    order = sorted(range(len(candidates)), key=lambda i: sum(floors[i]))  # stable
    for i in order:
        motions, timed, total = candidates[i], [], 0.0
        if sum(floors[i]) >= best_total:
            continue
        for j, motion in enumerate(motions):
            timed.append(timer(motion))
            total += timed[-1].duration
            if timed[-1].problem or total + sum(floors[i][j + 1:]) >= best_total:
                break
        if timed[-1].problem:
            problems[i] = (f"the motion '{motions[len(timed) - 1].name}' cannot be flown: "
                           f"{timed[-1].problem}")
            continue
        if len(timed) < len(motions) or total >= best_total:
            continue
        flown = [m.with_profile(t.profile).with_duration(t.duration)
                 for m, t in zip(motions, timed, strict=True)]
        hit = first_collision(Plan(tuple(flown)), vehicle.dimensions, obstacles)
        if hit is None:
            best, best_total = (motions, timed), total
        elif total < hit_first[0]:
            hit_first = (total, hit)
    if best is not None:
        return best
    if hit_first[1] is not None:
        raise Unreachable("every candidate route meets an obstacle; the fastest: "
                          f"{hit_first[1]}", None)
    raise Unreachable(problems[min(problems)], None)


def _motions(twists: list[Array], start: Array) -> list[KinematicMotion]:
    out, pose = [], start
    for twist in twists:
        out.append(KinematicMotion(describe_twist(twist), twist, pose, 1.0, QUINTIC))
        pose = out[-1].end
    return out


def thrust_energy(vehicle: Vehicle, motion: KinematicMotion, samples: int = 201,
                  allocator: Allocator | None = None) -> float:
    """Integral over the motion of |u(t)|^2 (N^2 s), bounded allocation, trapezoid rule."""
    allocator = allocator or Allocator(vehicle)
    force = MotionForce(vehicle, motion)
    t = np.linspace(0.0, motion.duration, samples)
    squares = [float(np.sum(allocator.bounded(force(s))[0] ** 2)) for s in t]
    return float(np.trapezoid(squares, t))


def energy_durations(vehicle: Vehicle, motions: list[KinematicMotion], shortest: list[float],
                     total_time: float | None, allocator: Allocator) -> list[float]:
    """Durations summing to ``total_time``, each at least its shortest, that minimise the
    total thrust energy (SLSQP). Stretching a profile keeps it inside the limits: sigma =
    A w - P is feasible at w = 0 (the attitudes are holdable) and at the shortest w, so at
    every w between (the feasible set is convex)."""
    low = list(shortest)
    total = total_time if total_time is not None else 2.0 * sum(low)
    if total < sum(low):
        raise PlanError(f"expected at least {sum(low):.2f} s (what the thrust limits need for "
                        "this route)", field="total_time", value=total)

    def energy(d: Array) -> float:
        return sum(thrust_energy(vehicle, m.with_duration(float(x)), 51, allocator)
                   for m, x in zip(motions, d, strict=True))

    start = np.array(low) * total / sum(low)
    res = minimize(energy, start, method="SLSQP", bounds=[(lo, total) for lo in low],
                   constraints=[{"type": "eq", "fun": lambda d: np.sum(d) - total}],
                   options={"ftol": 1e-10, "maxiter": 200})
    best = res.x if res.success and energy(res.x) <= energy(start) else start
    return [float(v) for v in best]
