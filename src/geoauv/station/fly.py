"""Fly a planned mission on a vehicle through a link (thesis section 4.3, left undone there).

The mission is planned and allocated as by ``mission run``. Open loop (``stream``): its motor
commands (NXT power per motor, 20 Hz) are streamed as Powers frames at their times; the
measured path drifts from the plan (docs/missions.md explains why the LAUV is laterally
unstable while it moves). Closed loop (``track``): every 1/20 s the controller of
:mod:`geoauv.control.flight` (LQR with its Kalman filter, or PD) reads the station's live
estimate -- accelerometer tilt, gyro yaw and rate, depth from the pressure sensor -- and sends
whole powers (error diffusion). Either way the start's commands are first held for the
estimator's gyro calibration (1 s); at the end, Stop. The telemetry is recorded and the
estimated attitude (and, from the virtual vehicle, the true pose) is compared with the plan.
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from geoauv import se3
from geoauv.allocation import dithered_powers
from geoauv.control.flight import Tracker
from geoauv.control.sensors import TiltRates, specific_force_reading
from geoauv.runner import Planned, fly
from geoauv.station import protocol as p
from geoauv.station.server import Station

COMMAND_HZ = 20.0
CALIBRATION_S = 1.2


@dataclass
class Schedule:
    t: np.ndarray  # s from the mission start
    powers: np.ndarray  # (n, motors) NXT power
    plan_euler: np.ndarray  # deg, zyx
    plan_position: np.ndarray  # m


def schedule(planned: Planned) -> Schedule:
    """The mission's motor commands and planned pose at COMMAND_HZ."""
    flight = fly(planned, sample_rate=COMMAND_HZ)
    powers = np.column_stack([dithered_powers(t.motor.curve_power, t.motor.curve_thrust,
                                              flight.thrust[:, k])
                              for k, t in enumerate(planned.vehicle.thrusters)])
    euler = np.degrees([se3.matrix_to_euler(g[:3, :3]) for g in flight.plan_pose])
    return Schedule(flight.t, powers, euler, flight.plan_pose[:, :3, 3])


async def stream(station: Station, plan: Schedule) -> list[dict]:
    """Send the schedule in real time; return one sample per telemetry received meanwhile."""
    samples: list[dict] = []
    start_of_flight = None

    def sample() -> None:
        if start_of_flight is not None:
            o = station.state["orientation"]
            samples.append({"t": time.monotonic() - start_of_flight, "roll": o["roll"],
                            "pitch": o["pitch"], "yaw": o["yaw"], "truth": station.state["truth"]})

    station.on_telemetry.append(sample)
    await _hold(station, plan)
    start_of_flight = time.monotonic()
    station.mission_started(start_of_flight)  # the page's mission clock
    for k, t in enumerate(plan.t):
        if station.stopped:
            break
        await asyncio.sleep(max(0.0, start_of_flight + t - time.monotonic()))
        await station.send_powers(tuple(int(v) for v in plan.powers[k]))
    await station.link.send(p.Stop(station.now_ms()))
    station.on_telemetry.remove(sample)
    return samples


def closed_loop_schedule(tracker: Tracker, planned: Planned) -> Schedule:
    """The plan at the tracker's command steps (powers: the feedforward's, for the hold)."""
    plan = planned.plan
    powers = np.column_stack([dithered_powers(t.motor.curve_power, t.motor.curve_thrust,
                                              tracker.feedforward[:, k])
                              for k, t in enumerate(planned.vehicle.thrusters)])
    euler = np.degrees([se3.matrix_to_euler(plan.pose(x)[:3, :3]) for x in tracker.t[:-1]])
    position = np.array([plan.pose(x)[:3, 3] for x in tracker.t[:-1]])
    return Schedule(tracker.t[:-1], powers, euler, position)


def _attitude_depth(station: Station, fallback_depth: float) -> tuple[np.ndarray, float]:
    """The station's estimated attitude R and depth (m; ``fallback_depth`` without a depth
    sensor)."""
    o = station.state["orientation"]
    rot = se3.euler_to_matrix(np.radians([o["roll"], o["pitch"], o["yaw"]]))
    return rot, (o["depth"] if o.get("depth") is not None else fallback_depth)


def _seen(station: Station, tracker: Tracker, t: float, rates: TiltRates) -> tuple:
    """What the controller sees now: pose and twist (x, y and the horizontal velocity from
    the plan, open loop; roll and pitch rates from the tilt's filtered derivative, yaw rate
    from the gyro) and the measurement (attitude, depth, gyro yaw rate, accelerometer's
    specific force)."""
    o = station.state["orientation"]
    plan_pose, plan_twist = tracker.plan.pose(t), tracker.plan.body_velocity(t)
    rot, depth = _attitude_depth(station, float(plan_pose[2, 3]))
    gyro = np.zeros(3)
    gyro[2] = np.radians(station.state["telemetry"]["gyro_deg_s"] - o["gyro_bias"])
    pose = se3.pose_matrix([plan_pose[0, 3], plan_pose[1, 3], depth], rot)
    twist = np.concatenate((rot.T @ plan_pose[:3, :3] @ plan_twist[:3],
                            [rates.omega[0], rates.omega[1], gyro[2]]))
    force = specific_force_reading(station.state["telemetry"]["accel"])
    return pose, twist, (rot, depth, gyro, force)


async def track(station: Station, tracker: Tracker, plan: Schedule) -> tuple:
    """Fly the plan closed loop on live telemetry with ``tracker`` and its
    :func:`closed_loop_schedule` (both made before the link is up: they take seconds on a
    loaded machine, and an event loop blocked for 0.5 s makes the station call the link
    lost and disarm); return (schedule, samples)."""
    samples: list[dict] = []
    start_of_flight = None
    rates = TiltRates()

    def sample() -> None:
        rates.update(station.state["telemetry"]["vehicle_ms"] / 1000.0,  # the vehicle's clock
                     *_attitude_depth(station, 0.0))
        if start_of_flight is not None:
            o = station.state["orientation"]
            samples.append({"t": time.monotonic() - start_of_flight, "roll": o["roll"],
                            "pitch": o["pitch"], "yaw": o["yaw"], "depth": o.get("depth"),
                            "truth": station.state["truth"]})

    station.on_telemetry.append(sample)
    await _hold(station, plan)
    start_of_flight = time.monotonic()
    k = 0
    while k < len(plan.t) and not station.stopped:
        await asyncio.sleep(max(0.0, start_of_flight + plan.t[k] - time.monotonic()))
        now = time.monotonic() - start_of_flight
        k = max(k, min(int(now / tracker.dt), len(plan.t) - 1))  # a late step is skipped
        u = tracker.command(k, now, *_seen(station, tracker, now, rates))
        k += 1
        powers, _ = tracker.powers(u)
        await station.send_powers(tuple(int(v) for v in powers))
    await station.link.send(p.Stop(station.now_ms()))
    station.on_telemetry.remove(sample)
    return plan, samples


async def _hold(station: Station, plan: Schedule) -> None:
    """Hold the start's commands while the estimator calibrates the gyro; heading: the
    plan's start."""
    hold = tuple(int(v) for v in plan.powers[0])
    until = time.monotonic() + CALIBRATION_S
    while time.monotonic() < until and not station.stopped:
        await station.send_powers(hold)
        await asyncio.sleep(1.0 / COMMAND_HZ)
    station.estimator.start_heading(float(plan.plan_euler[0, 2]))


def compare(plan: Schedule, samples: list[dict], folder: Path) -> dict:
    """Write flight.csv and flight.png (planned against measured); return the errors."""
    from geoauv.simulate import write_table

    t = np.array([s["t"] for s in samples])
    measured = np.array([[s["roll"], s["pitch"], s["yaw"]] for s in samples])
    planned = np.column_stack([np.interp(t, plan.t, plan.plan_euler[:, k]) for k in range(3)])
    wrap = lambda a: (a + 180.0) % 360.0 - 180.0  # noqa: E731
    error = wrap(measured - planned)
    truths = [s["truth"] for s in samples]
    have_truth = all(tr is not None for tr in truths) and truths
    columns = ["t", "plan_roll", "plan_pitch", "plan_yaw", "roll", "pitch", "yaw"]
    rows = [t, *planned.T, *measured.T]
    result = {"samples": int(t.size), "duration_s": float(t[-1]) if t.size else 0.0,
              "max_attitude_error_deg": [float(v) for v in np.abs(error).max(axis=0)]}
    if have_truth:
        position = np.array([[tr["x"], tr["y"], tr["z"]] for tr in truths])
        plan_pos = np.column_stack([np.interp(t, plan.t, plan.plan_position[:, k])
                                    for k in range(3)])
        columns += ["plan_x", "plan_y", "plan_z", "x", "y", "z"]
        rows += [*plan_pos.T, *position.T]
        result["max_position_error_m"] = float(np.linalg.norm(position - plan_pos,
                                                              axis=1).max())
    result.update(_flight_errors(t, plan, measured, samples, truths if have_truth else None))
    write_table(folder / "flight.csv", columns, np.column_stack(rows))
    _figure(t, planned, measured, rows[7:] if have_truth else None, folder / "flight.png")
    return result


def _flight_errors(t: np.ndarray, plan: Schedule, measured: np.ndarray, samples: list[dict],
                   truths: list[dict] | None) -> dict:
    """final_error and max_tracking_error as ``mission run`` gives them, from the vehicle's
    true pose when the link sends it (the virtual LAUV does), else from the estimate
    (attitude and depth only: nothing onboard measures horizontal position)."""
    from geoauv.control.flight import errors

    if not t.size:
        return {}
    plan_rot = [se3.euler_to_matrix(np.radians([np.interp(x, plan.t, plan.plan_euler[:, k])
                                                for k in range(3)])) for x in t]
    plan_pos = np.column_stack([np.interp(t, plan.t, plan.plan_position[:, k])
                                for k in range(3)])
    plan_pose = np.array([se3.pose_matrix(r, rot) for r, rot in zip(plan_pos, plan_rot,
                                                                      strict=True)])
    if truths is not None:
        position = np.array([[tr["x"], tr["y"], tr["z"]] for tr in truths])
        euler = np.array([[tr["roll"], tr["pitch"], tr["yaw"]] for tr in truths])
        source = "truth (the link sends the vehicle's true pose)"
    else:
        depth = [s["depth"] if s.get("depth") is not None else np.nan for s in samples]
        position = np.column_stack((plan_pos[:, :2], depth))
        euler = measured
        source = "estimate (attitude and depth; horizontal position not measured)"
    quats = np.array([se3.euler_to_quat(np.radians(e)) for e in euler])
    pos, att, dep = errors(plan_pose, np.column_stack((position, quats)))
    if truths is None:
        pos = np.full_like(pos, np.nan)
    return {"final_error": {"position_m": _num(pos[-1]), "attitude_deg": _num(att[-1]),
                            "depth_m": _num(dep[-1])},
            "max_tracking_error": {"position_m": _num(np.max(pos)), "attitude_deg":
                                   _num(np.max(att)), "depth_m": _num(np.nanmax(dep))},
            "measured_from": source}


def _num(value: float) -> float | None:
    return None if not np.isfinite(value) else float(value)


def _figure(t, planned, measured, position, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from geoauv.station.estimator import break_at_wraps

    panels = 3 + (3 if position is not None else 0)
    fig, axes = plt.subplots(panels, 1, figsize=(9, 2.0 * panels), sharex=True)
    for k, name in enumerate(("roll", "pitch", "yaw")):
        axes[k].plot(t, break_at_wraps(planned[:, k]), color="tab:blue", label="planned")
        axes[k].plot(t, break_at_wraps(measured[:, k]), color="tab:red", lw=1,
                     label="measured (estimator)")
        axes[k].set_ylabel(f"{name} (deg, ±180)")
        axes[k].grid(True, alpha=0.3)
        _min_span(axes[k], 2.0)
    if position is not None:
        for k, name in enumerate(("x", "y", "depth z")):
            axes[3 + k].plot(t, position[k], color="tab:blue", label="planned")
            axes[3 + k].plot(t, position[3 + k], color="tab:green", label="virtual vehicle")
            axes[3 + k].set_ylabel(f"{name} (m)")
            axes[3 + k].grid(True, alpha=0.3)
            _min_span(axes[3 + k], 0.02)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time t (s)")
    fig.suptitle("Mission flown open loop: planned against measured")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _min_span(ax, span: float) -> None:
    """At least ``span`` on the y axis: round-off (1e-16) is not drawn as a curve."""
    low, high = ax.get_ylim()
    if high - low < span:
        mid = 0.5 * (low + high)
        ax.set_ylim(mid - span / 2, mid + span / 2)
