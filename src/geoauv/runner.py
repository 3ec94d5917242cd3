"""Plan, allocate, simulate and compare a mission (the proof that a plan flies).

Two flights: :func:`fly` is the continuous proof -- the full dynamics (:mod:`geoauv.simulate`)
under the allocated thruster forces u(t) alone, from the mission's start pose at rest, never
seeing the planned trajectory (plan and model agree); :func:`fly_at_rate` flies the plan as a
link would, at a command rate with zero-order hold, closed loop or open, on a truth vehicle
that may differ from the planning model (:mod:`geoauv.control.flight`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from geoauv import se3
from geoauv.allocation import Allocator, thrust_to_power
from geoauv.control.flight import SATURATION_FRACTION, FlightResult, FlightSettings, errors
from geoauv.control.flight import fly as fly_closed_loop
from geoauv.errors import PlanError, attributed
from geoauv.feasibility import MotionReport, check_plan, shortest_duration
from geoauv.jsontext import write_json
from geoauv.mission import Mission, check_decoupling, load_mission
from geoauv.motion import Plan
from geoauv.obstacles import first_collision
from geoauv.options import DEFAULT_RTOL  # noqa: F401 (re-exported: the choices)
from geoauv.output import OutputFolder
from geoauv.ranges import Range
from geoauv.simulate import (
    SURFACE_TOLERANCE_M,
    TRAJECTORY_COLUMNS,
    SimulationResult,
    allocate_rows,
    check_run,
    integrate,
    planned_forcing,
    planned_samples,
    relative,
    write_table,
)
from geoauv.vehicle import Vehicle

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Planned:
    """A checked plan: every field decoupling, every motion realizable and within limits."""

    mission: Mission
    vehicle: Vehicle
    plan: Plan
    reports: list[MotionReport]


def plan_mission(mission: Mission, vehicle: Vehicle | None = None) -> Planned:
    """Build and check the plan of a mission; PlanError names the first problem found."""
    vehicle = vehicle or mission.load_vehicle()
    check_decoupling(mission, vehicle)
    plan = mission.plan()
    _check_below_surface(plan)
    reports = check_plan(vehicle, plan)
    for report in reports:
        _raise_if_infeasible(vehicle, plan, report)
    collision = first_collision(plan, vehicle.dimensions, mission.obstacles)
    if collision:
        raise PlanError(f"{collision}; move the segment or the obstacle (clearance "
                        f"{mission.obstacles.clearance:g} m around the vehicle's box)")
    return Planned(mission, vehicle, plan, reports)


def _check_below_surface(plan: Plan, samples: int = 101) -> None:
    """The planned path stays below the surface (z >= 0, z down): the model has no free
    surface, so a plan through it cannot be flown as planned."""
    for k, motion in enumerate(plan.motions, start=1):
        times = np.linspace(0.0, motion.duration, samples)
        for t, pose in zip(times, motion.poses(times), strict=True):
            z = float(pose[2, 3])
            if z < -SURFACE_TOLERANCE_M:
                raise PlanError(f"segment {k} '{motion.name}': rises above the surface "
                                f"(z = {z:.3g} m at t = {t:.2f} s of the segment; z points "
                                "down): expected a path below the surface, z >= 0; start "
                                "deeper or change the segment")


def plan_mission_ref(mission_ref: str, vehicle_ref: str | None = None) -> Planned:
    """Plan a built-in mission or mission file, flying ``vehicle_ref`` (a shipped name or file)
    instead of the mission's vehicle when given; the mission's failed thrusters apply."""
    mission = load_mission(mission_ref)
    vehicle = Vehicle.load(vehicle_ref) if vehicle_ref else None
    if vehicle and mission.failed_thrusters:
        with attributed(f"{mission.path}: field 'mission.failed_thrusters'"):
            vehicle = vehicle.without_thrusters(mission.failed_thrusters)
    with attributed(f"mission {mission_ref}"):  # an infeasible plan names segment and time
        return plan_mission(mission, vehicle)


def _raise_if_infeasible(vehicle: Vehicle, plan: Plan, report: MotionReport) -> None:
    where = f"segment {report.index + 1} '{report.name}'"
    if not report.realizable:
        t0, t1 = report.unrealizable[0]
        size = np.linalg.norm(report.outside, axis=1).max()
        raise PlanError(
            f"{where}: not realizable: gravity and buoyancy push along {report.direction}, "
            f"where the thrusters of {vehicle.name} cannot, from t = {t0:.2f} s to {t1:.2f} s "
            f"(up to {size:.3g} N); change the segment so that the attitudes on the way keep "
            f"that force in the thrusters' range (for a positively buoyant vehicle without sway "
            f"thrust: no roll)")
    if report.saturated:
        sat = max(report.saturations, key=lambda s: s.excess)
        motion = plan.motions[report.index]
        best = shortest_duration(vehicle, motion)
        advice = (f"the shortest duration that keeps every thruster in bounds is {best:.2f} s "
                  f"(now {motion.duration:g} s)" if best is not None else
                  "no duration helps: holding the attitudes on the way exceeds the limits")
        raise PlanError(
            f"{where}: thruster {sat.index + 1} ({sat.name}) would need {sat.peak:.3f} N from "
            f"t = {sat.t0:.2f} s to {sat.t1:.2f} s, beyond its limit {sat.limit:g} N; {advice}")


@dataclass(frozen=True)
class Flight:
    """Samples of a planned and simulated mission."""

    planned: Planned
    t: Array
    plan_pose: Array  # (N, 4, 4)
    plan_velocity: Array  # (N, 6)
    sim: SimulationResult
    sigma: Array  # (N, 6) N, N m
    thrust: Array  # (N, n) N
    rtol: float
    truth: Vehicle | None = None  # the flown vehicle when it is not the planning model
    result: FlightResult | None = None  # the command-rate flight (None: the continuous proof)
    surfaced: bool = False  # the simulated vehicle reached the surface and the run stopped

    def __str__(self) -> str:
        info = summary(self, self.result.settings.tolerance if self.result else (0.05, 2.0))
        fe, me = info["final_error"], info["max_tracking_error"]
        how = ("the continuous proof (open loop)" if info["rate_hz"] == 0 else
               f"{info['control']} control, {info['feedback']} feedback, {info['rate_hz']:g} "
               "Hz")
        return (f"{info['mission']} flown on {info['truth_vehicle']} under {how}: final error "
                f"{fe['position_m']:.4f} m, {fe['attitude_deg']:.3f} deg; largest "
                f"{me['position_m']:.4f} m, {me['attitude_deg']:.3f} deg; {info['flight']}")

    @property
    def position_error(self) -> Array:
        return np.linalg.norm(self.plan_pose[:, :3, 3] - self.sim.position, axis=1)

    @property
    def attitude_error(self) -> Array:
        """Angle (rad) of R_plan^T R_sim (:func:`geoauv.se3.attitude_angle`)."""
        return se3.attitude_angle(self.plan_pose[:, :3, :3], self.sim.rotation)


def _sample_times(plan: Plan, rate: float) -> list[Array]:
    """Per motion, mission times from its start to its end at about ``rate`` Hz."""
    out = []
    for motion, t0 in zip(plan.motions, plan.start_times, strict=True):
        count = max(2, math.ceil(motion.duration * rate) + 1)
        out.append(t0 + np.linspace(0.0, motion.duration, count))
    return out


def fly(planned: Planned, rtol: float = DEFAULT_RTOL, sample_rate: float = 10.0,
        truth: Vehicle | None = None) -> Flight:
    """Simulate the full dynamics under the allocated thrusts, motion by motion (continuous
    in time); ``truth`` flies instead of the planning model when given. The run stops where
    the simulated vehicle reaches the surface (``Flight.surfaced``)."""
    check_run(planned.plan.duration, rtol, sample_rate, Range("s", 0.0, open_low=True))
    vehicle, plan = planned.vehicle, planned.plan
    allocator = Allocator(vehicle)
    forces = plan.motion_forces(vehicle)
    start = plan.motions[0].start
    y = np.concatenate((start[:3, 3], se3.matrix_to_quat(start[:3, :3]), np.zeros(6)))
    pieces = []
    for force, t0, times in zip(forces, plan.start_times, _sample_times(plan, sample_rate),
                                strict=True):
        sigma = planned_forcing(force, allocator, t0, truth)
        piece = integrate(truth or vehicle, sigma, y, (times[0], times[-1]), times,
                          relative(rtol), stop_at_surface=True)
        pieces.append(piece)
        y = piece.state()
        if piece.surfaced:
            break
    keep = [slice(None)] + [slice(1, None)] * (len(pieces) - 1)  # boundaries once
    sim = SimulationResult(*(np.concatenate([getattr(p, f)[k] for p, k in zip(pieces, keep,
                                                                              strict=True)])
                             for f in ("t", "position", "quaternion", "body_velocity")))
    sigma, poses, velocity = planned_samples(plan, forces, sim.t)
    return Flight(planned, sim.t, poses, velocity, sim, sigma, allocate_rows(allocator, sigma),
                  rtol, truth=truth, surfaced=pieces[-1].surfaced)


def fly_at_rate(planned: Planned, truth: Vehicle | None = None,
                settings: FlightSettings | None = None, tracker=None) -> Flight:
    """Fly the plan at the command rate (:func:`geoauv.control.flight.fly`, with
    ``tracker``, a Tracker of the same plan and settings, if given) as a Flight: samples at
    the command steps and the end; row k's thrust is held on [t_k, t_k+1)."""
    settings = settings or FlightSettings()
    result = fly_closed_loop(planned, truth or planned.vehicle, settings, tracker)
    states = result.states
    sim = SimulationResult(result.t, states[:, :3], states[:, 3:7], states[:, 7:])
    thrust = np.vstack((result.commands, result.commands[-1:]))  # held through the end
    sigma = thrust @ planned.vehicle.thruster_matrix.T
    return Flight(planned, result.t, result.plan_pose, result.plan_velocity, sim, sigma, thrust,
                  settings.rtol, truth=truth, result=result, surfaced=result.surfaced)


def _pose_dict(position: Array, rot: Array) -> dict[str, list[float]]:
    return {"position": [float(v) for v in position],
            "euler_deg": [float(v) for v in np.degrees(se3.matrix_to_euler(rot))]}


def flight_summary(flight: Flight, tolerance: tuple[float, float] = (0.05, 2.0)) -> dict:
    """The flight's fields of summary.json: how it was flown and how far off the plan."""
    result = flight.result
    if result is not None:
        s = result.settings
        return {"control": s.control, "feedback": s.feedback, "rate_hz": s.rate_hz,
                "quantize": s.quantize, "latency_s": s.latency_s,
                "disturbance_gain": s.disturbance_gain if s.control == "lqr" else 0.0,
                "truth_vehicle": result.truth_vehicle,
                "horizontal_position": "open loop (no onboard sensor)"
                if result.horizontal_open_loop else "closed loop",
                "final_error": result.final_error,
                "max_tracking_error": result.max_tracking_error,
                "saturated_fraction": result.saturated_fraction,
                "tolerance": {"position_m": s.tolerance[0], "attitude_deg": s.tolerance[1]},
                "flight": result.flight, "surfaced": result.surfaced,
                **({"learnt": result.learnt} if result.learnt else {}),
                **({"lqr_scales": s.weights.scales()} if s.margin_gains else {})}
    states = np.column_stack((flight.sim.position, flight.sim.quaternion))
    pos, att, depth = errors(flight.plan_pose, states)
    final = {"position_m": float(pos[-1]), "attitude_deg": float(att[-1]),
             "depth_m": float(depth[-1])}
    within = final["position_m"] <= tolerance[0] and final["attitude_deg"] <= tolerance[1]
    low, high = flight.planned.vehicle.thrust_limits
    at_limit = np.any((flight.thrust >= SATURATION_FRACTION * high)
                      | (flight.thrust <= SATURATION_FRACTION * low), axis=1)
    return {"control": "open", "feedback": "none", "rate_hz": 0.0,
            "truth_vehicle": (flight.truth or flight.planned.vehicle).name,
            "final_error": final,
            "max_tracking_error": {"position_m": float(pos.max()),
                                   "attitude_deg": float(att.max()),
                                   "depth_m": float(depth.max())},
            "saturated_fraction": float(at_limit.mean()),
            "tolerance": {"position_m": tolerance[0], "attitude_deg": tolerance[1]},
            "flight": "within tolerance" if within else "off the plan"}


def summary(flight: Flight, tolerance: tuple[float, float] = (0.05, 2.0)) -> dict:
    """What `mission run` writes to summary.json (``tolerance`` applies to the continuous
    proof; a command-rate flight carries its own)."""
    planned = flight.planned
    mission, vehicle, plan = planned.mission, planned.vehicle, planned.plan
    end = plan.motions[-1].end
    low, high = vehicle.thrust_limits
    return {
        "mission": mission.name,
        "description": mission.description,
        "vehicle": vehicle.name,
        "duration_s": plan.duration,
        "start": _pose_dict(mission.start_position, se3.euler_to_matrix(mission.start_euler)),
        "final_planned": _pose_dict(end[:3, 3], end[:3, :3]),
        "final_simulated": flight.sim.final_pose(),
        "max_position_error_m": float(flight.position_error.max()),
        "max_attitude_error_rad": float(flight.attitude_error.max()),
        "peak_thrust_N": [float(v) for v in np.abs(flight.thrust).max(axis=0)],
        "thrust_limits_N": [[float(a), float(b)] for a, b in zip(low, high, strict=True)],
        "thrusters": [t.name for t in vehicle.thrusters],
        "saturated": any(r.saturated for r in planned.reports),
        "realizable": all(r.realizable for r in planned.reports),
        "rtol": flight.rtol,
        "surfaced": flight.surfaced,
        "end_time_s": float(flight.t[-1]),
        "segments": [
            {"name": m.name, "field": [float(v) for v in m.twist],
             "field_units": "m, m, m, rad, rad, rad (displacement twist, body axes)",
             "start_s": float(t0), "duration_s": m.duration, "reparameterization": m.profile.name,
             "peak_thrust_N": float(r.peak_thrust.max()),
             "peak_thrust_per_thruster_N": [float(v) for v in r.peak_thrust]}
            for m, t0, r in zip(plan.motions, plan.start_times, planned.reports, strict=True)
        ],
    } | flight_summary(flight, tolerance)


def write_outputs(flight: Flight, folder: str | Path, figures: bool = True,
                  compare: Flight | None = None, extra: dict | None = None,
                  tolerance: tuple[float, float] = (0.05, 2.0)) -> list[Path]:
    """Write summary.json (with the entries of ``extra`` added), controls.csv,
    motor_commands.csv, trajectory.csv and figures into ``folder`` through
    :class:`~geoauv.output.OutputFolder` (staged, then renamed: a failure leaves nothing
    half-written there). ``compare`` (the open-loop flight of the same plan) is drawn beside a
    command-rate flight; ``tolerance`` (m, deg) judges the continuous proof (:func:`summary`).
    Returns the paths written."""
    output = OutputFolder(folder)
    with output as stage:
        write_files(flight, stage, figures, compare, extra, tolerance)
    return output.written


def write_files(flight: Flight, folder: Path, figures: bool = True,
                compare: Flight | None = None, extra: dict | None = None,
                tolerance: tuple[float, float] = (0.05, 2.0)) -> None:
    """The files of :func:`write_outputs`, written straight into an existing ``folder``."""
    extra = extra or {}
    vehicle = flight.planned.vehicle
    n = len(vehicle.thrusters)
    info = summary(flight, tolerance)
    if compare is not None:
        info["open_loop"] = flight_summary(compare)
    write_json(folder / "summary.json", info | extra)
    u_names = [f"u_{k}" for k in range(1, n + 1)]
    rows = slice(None) if flight.result is None else slice(None, -1)  # one row per step
    columns = [flight.t[rows], flight.sigma[rows], flight.thrust[rows]]
    if flight.result is not None:
        truth = flight.truth or vehicle
        columns += [flight.result.feedforward,
                    flight.result.delivered * [t.efficiency for t in truth.thrusters]]
        u_names += [f"feedforward_{k}" for k in range(1, n + 1)]
        u_names += [f"delivered_{k}" for k in range(1, n + 1)]  # what the flown vehicle made
    write_table(folder / "controls.csv", ["t"] + [f"sigma_{k}" for k in range(1, 7)] + u_names,
                np.column_stack(columns))
    if flight.result is not None and flight.result.powers is not None:
        powers = flight.result.powers
    else:
        powers = np.column_stack([thrust_to_power(t.motor.curve_power, t.motor.curve_thrust,
                                                  flight.thrust[rows, k])
                                  for k, t in enumerate(vehicle.thrusters)])
    write_table(folder / "motor_commands.csv",
                ["t"] + [f"power_{k}" for k in range(1, n + 1)],
                np.column_stack((flight.t[rows], powers)))
    plan_table = np.column_stack((
        flight.plan_pose[:, :3, 3],
        np.array([se3.matrix_to_euler(r) for r in flight.plan_pose[:, :3, :3]]),
        flight.plan_velocity))
    names = TRAJECTORY_COLUMNS[1:]
    write_table(folder / "trajectory.csv",
                ["t"] + [f"plan_{c}" for c in names] + [f"sim_{c}" for c in names],
                np.column_stack((flight.t, plan_table, flight.sim.table()[:, 1:])))
    if figures:
        from geoauv.plots import mission_figures

        mission_figures(flight, folder)
        if flight.result is not None:
            from geoauv.control.figures import control_figures

            control_figures(flight, folder, compare)
