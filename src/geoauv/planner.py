"""A planner that finds the path by itself: start to goal by concatenated kinematic motions.

The vehicle is at rest at the start and at the goal. The plan is built from the pure motions
that are decoupling for the thrusters that remain (``geoauv dvf --thrusters``), in an order
that keeps every attitude on the way holdable against gravity and buoyancy (for the LAUV:
no roll, and a yaw only when level):

1. level out (pitch to 0);
2. translate: turn (yaw) towards the goal, then surge the horizontal distance and heave the
   depth difference, or, without heave, pitch to aim at the goal, surge, and level again;
3. turn (yaw) to the goal's heading, then pitch to the goal's pitch.

Each motion gets the shortest duration the thrust limits allow (bisection, see
:func:`geoauv.feasibility.shortest_duration`), with a margin; or, with the energy objective,
the durations that minimise the integral of the squared thruster forces for a given total
time. A goal that cannot be reached (or held) is explained, with the nearest goal that can.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize

from geoauv import se3
from geoauv.allocation import Allocator
from geoauv.decoupling import check_field, thruster_inputs
from geoauv.dynamics import restoring_force
from geoauv.errors import PlanError
from geoauv.feasibility import direction_name, shortest_duration
from geoauv.mission import MOTIONS, Mission, Segment, describe_twist
from geoauv.motion import QUINTIC, KinematicMotion, MotionForce
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]
EPS_POSITION = 1e-9  # m: displacements below this are not flown
EPS_ANGLE = 1e-9  # rad
DURATION_MARGIN = 1.01  # on top of the bisection's shortest duration (sampled check)


class Unreachable(PlanError):
    """The goal cannot be reached or held with the thrusters that remain."""

    def __init__(self, reason: str, nearest: tuple[Array, Array] | None) -> None:
        self.reason, self.nearest = reason, nearest
        text = f"goal unreachable: {reason}"
        if nearest is not None:
            pos, eul = nearest
            text += (f"; the nearest goal that can be reached is "
                     f"--to {','.join(f'{v:.6g}' for v in pos)},"
                     f"{','.join(f'{v:.6g}' for v in np.degrees(eul))}")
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
    position: Array
    euler: Array  # current attitude (roll, pitch, yaw) in rad, roll kept at its start value
    twists: list[Array]

    def move(self, motion: str, amount: float, why: str) -> None:
        if abs(amount) <= (EPS_POSITION if MOTIONS.index(motion) < 3 else EPS_ANGLE):
            return
        if motion not in self.available:
            raise _Missing(motion, why)
        twist = np.zeros(6)
        twist[MOTIONS.index(motion)] = amount
        self.twists.append(twist)
        pose = se3.pose_matrix(self.position, se3.euler_to_matrix(self.euler)) @ se3.exp(twist)
        self.position = pose[:3, 3]
        self.euler = se3.matrix_to_euler(pose[:3, :3])


class _Missing(Exception):
    def __init__(self, motion: str, why: str) -> None:
        super().__init__(motion, why)
        self.motion, self.why = motion, why


def route(available: set[str], start_pos: Array, start_euler: Array, goal_pos: Array,
          goal_euler: Array) -> list[Array]:
    """The displacement twists of the route (see the module docstring); raises _Missing."""
    b = _Builder(available, np.array(start_pos, float), np.array(start_euler, float), [])
    if abs(_wrap(goal_euler[0] - start_euler[0])) > EPS_ANGLE:
        raise _Missing("roll", "to change the roll")
    b.move("pitch", -b.euler[1], "to level out before turning")
    d = np.asarray(goal_pos, float) - b.position
    horizontal, depth = float(np.hypot(d[0], d[1])), float(d[2])
    if horizontal > EPS_POSITION:
        b.move("yaw", _wrap(np.arctan2(d[1], d[0]) - b.euler[2]), "to turn towards the goal")
        if "heave" in available or abs(depth) <= EPS_POSITION:
            b.move("surge", horizontal, "to cover the horizontal distance")
            b.move("heave", depth, "to change depth")
        else:
            aim = float(np.arctan2(-depth, horizontal))
            b.move("pitch", aim, "to aim at the goal (no heave)")
            b.move("surge", float(np.hypot(horizontal, depth)), "to reach the goal")
            b.move("pitch", -aim, "to level out after the climb or dive")
    elif abs(depth) > EPS_POSITION:
        if "heave" in available:
            b.move("heave", depth, "to change depth")
        else:
            aim = -np.sign(depth) * np.pi / 2
            b.move("pitch", aim, "to point up or down (no heave)")
            b.move("surge", abs(depth), "to change depth")
            b.move("pitch", -aim, "to level out")
    b.move("yaw", _wrap(goal_euler[2] - b.euler[2]), "to turn to the goal's heading")
    b.move("pitch", _wrap(goal_euler[1] - b.euler[1]), "to take the goal's pitch")
    return b.twists


def nearest_goal(available: set[str], start_pos: Array, start_euler: Array, goal_pos: Array,
                 goal_euler: Array) -> tuple[Array, Array]:
    """The goal with every coordinate the missing motions cannot change taken from the start
    (roll 0 where roll cannot be held, horizontal position and heading kept without surge or
    yaw, depth kept without heave and surge, pitch kept without pitch)."""
    pos, eul = np.array(goal_pos, float), np.array(goal_euler, float)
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
class PlannedRoute:
    """The planner's answer: a mission, and the time of the same route at fixed durations."""

    mission: Mission
    available: set[str]
    lost: tuple[int, ...]
    fixed_duration_total: float
    shortest: list[float]

    @property
    def total(self) -> float:
        return float(sum(s.duration for s in self.mission.segments))


def plan_route(vehicle: Vehicle, start: tuple[ArrayLike, ArrayLike],
               goal: tuple[ArrayLike, ArrayLike], failed: tuple[int, ...] = (),
               objective: str = "time", total_time: float | None = None,
               fixed_duration: float = 30.0, name: str = "plan",
               vehicle_ref: str = "lauv") -> PlannedRoute:
    """Plan from rest at ``start`` to rest at ``goal`` ((position m, Euler rad) each).

    ``vehicle_ref`` is how the written mission names the vehicle (a shipped name or an
    absolute path).
    """
    start_pos, start_eul = (np.asarray(v, dtype=float) for v in start)
    goal_pos, goal_eul = (np.asarray(v, dtype=float) for v in goal)
    available = available_motions(vehicle, failed)
    allocator = _allocator(vehicle, failed)
    for what, eul in (("start", start_eul), ("goal", goal_eul)):
        problem = hold_problem(vehicle, allocator, se3.euler_to_matrix(eul))
        if problem:
            nearest = None
            if what == "goal":
                held = _holdable_near(vehicle, allocator, eul)
                nearest = (goal_pos, held) if held is not None else None
            raise Unreachable(f"the {what} attitude cannot be held at rest: {problem}", nearest)
    try:
        twists = route(available, start_pos, start_eul, goal_pos, goal_eul)
    except _Missing as missing:
        lost = f" (lost thrusters {','.join(map(str, failed))})" if failed else ""
        have = ", ".join(m for m in MOTIONS if m in available) or "none"
        reason = (f"it needs a {missing.motion} motion {missing.why}, which is not decoupling "
                  f"for the remaining thrusters{lost}; decoupling pure motions: {have}")
        near = nearest_goal(available, start_pos, start_eul, goal_pos, goal_eul)
        if np.allclose(near[0], start_pos) and np.allclose(near[1], start_eul):
            raise Unreachable(reason + "; nothing of this goal can be reached", None) from None
        raise Unreachable(reason, near) from None
    if not twists:
        raise PlanError("the goal is the start: nothing to plan")
    pose = se3.pose_matrix(start_pos, se3.euler_to_matrix(start_eul))
    motions = []
    for twist in twists:
        motions.append(KinematicMotion(describe_twist(twist), twist, pose, 1.0, QUINTIC))
        pose = motions[-1].end
    shortest = [_shortest(vehicle, m, failed) for m in motions]
    if objective == "energy":
        durations = energy_durations(vehicle, motions, shortest, total_time, failed)
    else:
        durations = [DURATION_MARGIN * s for s in shortest]
    mission = Mission(
        name=name, description=f"planned by geoauv plan ({objective})", vehicle=vehicle_ref,
        start_position=start_pos, start_euler=start_eul,
        segments=tuple(Segment(m.name, m.twist, d, QUINTIC)
                       for m, d in zip(motions, durations, strict=True)),
        failed_thrusters=tuple(failed))
    return PlannedRoute(mission, available, tuple(failed), fixed_duration * len(motions),
                        shortest)


def _allocator(vehicle: Vehicle, failed: tuple[int, ...]) -> Allocator:
    return Allocator(vehicle.without_thrusters(failed))


def _shortest(vehicle: Vehicle, motion: KinematicMotion, failed: tuple[int, ...]) -> float:
    best = shortest_duration(vehicle.without_thrusters(failed), motion)
    if best is None:
        raise Unreachable(f"the motion '{motion.name}' cannot be flown within the thrust "
                          "limits at any speed (holding the attitudes on the way exceeds them)",
                          None)
    return best


def thrust_energy(vehicle: Vehicle, motion: KinematicMotion, samples: int = 201,
                  allocator: Allocator | None = None) -> float:
    """Integral over the motion of |u(t)|^2 (N^2 s), bounded allocation, trapezoid rule."""
    allocator = allocator or Allocator(vehicle)
    force = MotionForce(vehicle, motion)
    t = np.linspace(0.0, motion.duration, samples)
    squares = [float(np.sum(allocator.bounded(force(s))[0] ** 2)) for s in t]
    return float(np.trapezoid(squares, t))


def energy_durations(vehicle: Vehicle, motions: list[KinematicMotion], shortest: list[float],
                     total_time: float | None, failed: tuple[int, ...]) -> list[float]:
    """Durations summing to ``total_time`` that minimise the total thrust energy (SLSQP)."""
    low = [DURATION_MARGIN * s for s in shortest]
    total = total_time if total_time is not None else 2.0 * sum(low)
    if total < sum(low):
        raise PlanError(f"--total-time {total:g} s: the thrust limits need at least "
                        f"{sum(low):.2f} s for this route")
    reduced = vehicle.without_thrusters(failed)
    allocator = Allocator(reduced)

    def energy(d: Array) -> float:
        return sum(thrust_energy(reduced, m.with_duration(float(x)), 51, allocator)
                   for m, x in zip(motions, d, strict=True))

    start = np.array(low) * total / sum(low)
    res = minimize(energy, start, method="SLSQP", bounds=[(lo, total) for lo in low],
                   constraints=[{"type": "eq", "fun": lambda d: np.sum(d) - total}],
                   options={"ftol": 1e-10, "maxiter": 200})
    best = res.x if res.success and energy(res.x) <= energy(start) else start
    return [float(v) for v in best]
