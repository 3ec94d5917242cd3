"""Fly a planned mission on a vehicle through a link (thesis section 4.3, left undone there).

The mission is planned and allocated as by ``mission run``. Open loop (``stream``): its motor
commands (NXT power per motor, 20 Hz) are streamed as Powers frames at their times; the
measured path drifts from the plan (docs/missions.md explains why the LAUV is laterally
unstable while it moves). Closed loop (``track``): every 1/20 s the controller of
:mod:`geoauv.control.flight` (LQR with its Kalman filter, or PD) reads the station's live
estimate -- accelerometer tilt, gyro yaw and rate, depth from the pressure sensor -- and sends
whole powers (error diffusion). Either way the vehicle's telemetry is first compared with the
mission's start (``start_mismatch``: a flight never starts off it silently), then the vehicle
is held still, motors off, while the estimator calibrates the gyro (as long as the offline
flights, sensing/onboard.CALIBRATION_S); at the end, Stop. The telemetry is recorded and the
estimated attitude (and, from the virtual vehicle, the true pose) is compared with the plan.

Real time (``CommandLoop``): the commands are timed by a thread of their own on the monotonic
clock, apart from the event loop that handles telemetry, pages and recording: each step is
computed at its deadline from the newest estimate and the measured time; a missed deadline
is skipped, not caught up; the frame is written to the link from that thread (TCP, serial:
``send_now``), or through the event loop where the link needs it (NXT). Telemetry older than
``TELEMETRY_GAP_S`` (or a restarted vehicle) stops the flight with a message; a shorter gap
is bridged by the estimate last received (and, LQR, its Kalman filter's prediction over the
steps since its last command; with ``--predict`` the latency predictor carries that estimate
over at most the latency and one command step,
:data:`geoauv.control.flight.PREDICT_BEYOND_LATENCY`, not over the whole gap).
"""

from __future__ import annotations

import asyncio
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from geoauv import se3
from geoauv.allocation import dithered_powers
from geoauv.control.flight import Tracker
from geoauv.errors import InputError
from geoauv.runner import Planned, fly
from geoauv.sensing.onboard import TiltRates, specific_force_reading
from geoauv.station import protocol as p
from geoauv.station.executor import WATCHDOG_S
from geoauv.station.server import Station

COMMAND_HZ = 20.0
MIN_HOLD_S = 1.2  # the start's commands are held at least this long (and until calibrated)
CALIBRATION_WAIT_S = 10.0  # the gyro not calibrated after this long of holding: refused
TELEMETRY_GAP_S = 0.5  # telemetry older than this stops the flight (the station's LINK_LOST_S)
ECHO_AGE_S = 1.0  # the newest of the flight's commands the vehicle echoes older than this
# (beyond the link's latency and jitter): they do not reach it (another station commands it
# or took command: station --take-over), the flight is stopped
LOST_ATTITUDE_DEG = 30.0  # the estimate this far off the plan's attitude: control is lost (a
# flight on its plan stays within a few deg, open loop on lauv too), the flight is stopped
START_DEPTH_M = 0.10  # the vehicle's depth within this of the mission's start,
START_ANGLE_DEG = 3.0  # its roll and pitch (and, from a virtual vehicle, yaw) within this,
START_POSITION_M = 0.10  # and (virtual vehicle) its horizontal position within this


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


@dataclass
class CommandLoop:
    """The flight's command timer: a thread of its own on the monotonic clock.

    ``run(step)`` calls ``step(k, t)`` at each deadline k / ``rate_hz`` (t: the measured time
    since the start, s) until ``steps`` deadlines have passed or ``step`` returns None; what
    it returns (NXT powers) is sent to the vehicle. A deadline already missed is skipped; a
    step begun more than the vehicle's watchdog (executor.WATCHDOG_S) after the one before
    (the station stalled: the vehicle stopped its motors meanwhile) ends the flight, the
    reason in ``stopped_why``. ``computed_late_ms``: how late each step began;
    ``written_late_ms``: how late its frame was written to the link (both against the
    deadline). The frame is written from the thread where the link can
    (``Station.send_powers_now``), else on the event loop."""

    station: Station
    steps: int
    rate_hz: float = COMMAND_HZ
    started: float | None = None  # time.monotonic() of the first deadline
    stopped_why: str = ""
    skipped: int = 0
    computed_late_ms: list[float] = field(default_factory=list)
    written_late_ms: list[float] = field(default_factory=list)

    async def run(self, step: Callable[[int, float], tuple[int, ...] | None]) -> None:
        loop = asyncio.get_running_loop()
        halt = threading.Event()
        self.started = time.monotonic() + 0.05  # the thread starts before the first deadline
        worker = asyncio.ensure_future(asyncio.to_thread(self._timer, step, loop, halt))
        try:
            await asyncio.shield(worker)
        finally:
            halt.set()  # cancelled (Ctrl-C, the station ends): the thread stops at its next tick

    def _timer(self, step, loop: asyncio.AbstractEventLoop, halt: threading.Event) -> None:
        period, k, previous = 1.0 / self.rate_hz, 0, None
        while k < self.steps and not halt.is_set() and not self.station.stopped:
            deadline = self.started + k * period
            if halt.wait(max(0.0, deadline - time.monotonic())):
                return
            now = time.monotonic() - self.started
            if previous is not None and now - previous > WATCHDOG_S:
                self.stopped_why = (f"no command for {now - previous:.2f} s (the station "
                                    f"stalled; beyond the vehicle's {WATCHDOG_S:g} s watchdog, "
                                    "which stopped its motors): flight stopped")
                return
            previous = now
            self.computed_late_ms.append(1000.0 * (now - k * period))
            powers = step(k, now)
            if powers is None:
                return
            if self.station.send_powers_now(powers, loop):  # straight to the link
                self.written_late_ms.append(1000.0 * (time.monotonic() - deadline))
            else:  # a link the loop must write (NXT)
                asyncio.run_coroutine_threadsafe(self._send(powers, deadline), loop)
            following = max(k + 1, math.floor(now / period) + 1)  # a missed deadline: skipped
            self.skipped += following - k - 1
            k = following

    async def _send(self, powers: tuple[int, ...], deadline: float) -> None:
        await self.station.send_powers(powers)
        self.written_late_ms.append(1000.0 * (time.monotonic() - deadline))

    def timing(self) -> dict:
        """Command timing: lateness against the deadlines (ms, p50/p99/max), skipped steps."""
        def stats(values: list[float]) -> dict:
            if not values:
                return {}
            v = np.abs(np.asarray(values))
            return {"p50_ms": round(float(np.percentile(v, 50)), 3),
                    "p99_ms": round(float(np.percentile(v, 99)), 3),
                    "max_ms": round(float(v.max()), 3)}
        return {"computed": stats(self.computed_late_ms), "written": stats(self.written_late_ms),
                "skipped_steps": self.skipped, "steps": len(self.computed_late_ms)}


def _still_flying(station: Station, loop: CommandLoop, restarts: int, flying_s: float,
                  delay_s: float = 0.0) -> bool:
    """False, with the reason in ``loop.stopped_why``, once the telemetry is older than
    TELEMETRY_GAP_S, the vehicle restarted, the station disarmed (a bad telemetry frame,
    the link called lost, a page's disarm: a disarmed station sends heartbeats, motors off,
    for the flight's commands, and the flight is not re-armed) or the vehicle does not take
    the flight's commands (:func:`untaken`; ``flying_s``: s since the first command,
    ``delay_s``: the link's latency and jitter, s)."""
    age = time.monotonic() - (station.last_telemetry or 0.0)
    if age > TELEMETRY_GAP_S:
        loop.stopped_why = (f"no telemetry for {age:.2f} s (beyond {TELEMETRY_GAP_S:g} s): "
                            "flight stopped")
    elif station.estimator.restarts != restarts:
        loop.stopped_why = "the vehicle restarted during the flight: flight stopped"
    elif not station.armed and not station.stopped:  # STOP: the loop's own end
        loop.stopped_why = f"disarmed ({station.disarm_reason}): flight stopped, motors off"
    elif why := untaken(station, flying_s, delay_s):
        loop.stopped_why = f"{why}: flight stopped"
    return not loop.stopped_why


def echo_age(station: Station) -> float:
    """How old (s, on the station's clock) the newest of the station's commands is that the
    vehicle says it took: its telemetry's ``echo_ms`` (the ``sent_ms`` of the last command
    it took, heartbeats included; docs/protocol.md) against now, modulo the clock's 2^32 ms.
    Another station's command, stamped on that station's clock, reads as its clock's offset
    (ahead of this one: about 49 days)."""
    return (station.now_ms() - station.state["telemetry"]["echo_ms"]) % 2**32 / 1000.0


def untaken(station: Station, flying_s: float, delay_s: float) -> str:
    """Why the vehicle is not taking the flight's commands, in one line, or "": none it
    echoes of the last ECHO_AGE_S beyond ``delay_s`` (the link's latency and jitter, s), once
    the flight has sent them that long (``flying_s``: s since its first command; the
    vehicle-sim takes no heartbeat before a station's first command). A virtual vehicle
    takes one station's commands at a time (docs/protocol.md, "Several connections"):
    another that commands it, or took command (station --take-over), leaves the flight's
    dropped."""
    limit, age = ECHO_AGE_S + delay_s, min(echo_age(station), flying_s)
    if age <= limit:
        return ""
    return (f"the vehicle takes none of this station's commands (none of the last {age:.2f} "
            f"s, beyond {limit:g} s): another station commands it (close it, or fly with "
            "--take-over)")


async def stream(station: Station, plan: Schedule) -> tuple[list[dict], CommandLoop]:
    """Send the schedule in real time (``CommandLoop``: the plan's powers at the measured
    time) while the estimated attitude stays within LOST_ATTITUDE_DEG of the plan's; return
    one sample per telemetry received meanwhile, and the loop (its timing)."""
    samples: list[dict] = []
    timer = CommandLoop(station, len(plan.t))

    def sample() -> None:
        if timer.started is not None:
            o = station.state["orientation"]
            samples.append({"t": time.monotonic() - timer.started, "roll": o["roll"],
                            "pitch": o["pitch"], "yaw": o["yaw"], "truth": station.state["truth"]})

    station.on_telemetry.append(sample)
    await _hold(station, plan)
    restarts = station.estimator.restarts

    def step(k: int, now: float) -> tuple[int, ...] | None:
        if not _still_flying(station, timer, restarts, now):
            return None
        index = min(int(round(now * timer.rate_hz)), len(plan.t) - 1)
        planned = se3.euler_to_matrix(np.radians(plan.plan_euler[index]))
        if lost := _lost_attitude(planned, now, _attitude_depth(station, 0.0)[0]):
            timer.stopped_why = lost
            return None
        return tuple(int(v) for v in plan.powers[index])

    station.mission_started(time.monotonic() + 0.05)  # the page's mission clock
    await _fly(station, timer, step)
    station.on_telemetry.remove(sample)
    return samples, timer


async def _fly(station: Station, timer: CommandLoop, step) -> None:
    """Run the command loop, then Stop; say why it stopped early, if it did."""
    try:
        await timer.run(step)
    finally:
        await station.link.send(p.Stop(station.now_ms()))
    if timer.stopped_why:
        from geoauv.station.log import say

        say("mission fly", timer.stopped_why)
        station.broadcast({"type": "notice", "text": timer.stopped_why})


def closed_loop_schedule(tracker: Tracker, planned: Planned) -> Schedule:
    """The plan at the tracker's command steps (powers: the feedforward's, for the hold)."""
    plan = planned.plan
    powers = np.column_stack([dithered_powers(t.motor.curve_power, t.motor.curve_thrust,
                                              tracker.feedforward[:, k])
                              for k, t in enumerate(planned.vehicle.thrusters)])
    euler = np.degrees([se3.matrix_to_euler(plan.pose(x)[:3, :3]) for x in tracker.t[:-1]])
    position = np.array([plan.pose(x)[:3, 3] for x in tracker.t[:-1]])
    return Schedule(tracker.t[:-1], powers, euler, position)


def warm_up(tracker: Tracker) -> None:
    """Two commands of a copy of ``tracker`` at the plan's start, before the link is up: the
    first calls compile or load the filter's kernels (16 s on the loaded machine, which, in
    flight, left the vehicle without commands); the second step runs the filter's
    prediction and the model's own acceleration, which the first has no thrust for."""
    twin = tracker.fresh()
    pose, twist = twin.plan.pose(0.0), twin.plan.body_velocity(0.0)
    force = specific_force_reading((0, 0, -200))
    for k in range(min(2, twin.steps)):
        twin.powers(twin.command(k, 0.0, pose, twist, (pose[:3, :3], float(pose[2, 3]),
                                                        np.zeros(3), force)))


def measurement_age(station: Station, latency_s: float) -> float:
    """How old (s) the station's estimate is now: the link's ``latency_s`` (a telemetry
    frame's age when it arrives) plus the time since the newest frame arrived (measured on
    the monotonic clock). The command of a step is computed from the measurement this old:
    ``mission run --latency``'s meaning (control/flight.py), whose lag the tracker's
    observer and predictor take from ``t_seen``."""
    return latency_s + max(0.0, time.monotonic() - (station.last_telemetry or time.monotonic()))


def _attitude_depth(station: Station, fallback_depth: float) -> tuple[np.ndarray, float]:
    """The station's estimated attitude R and depth (m; ``fallback_depth`` without a depth
    sensor)."""
    o = station.state["orientation"]
    rot = se3.euler_to_matrix(np.radians([o["roll"], o["pitch"], o["yaw"]]))
    return rot, (o["depth"] if o.get("depth") is not None else fallback_depth)


def _seen(station: Station, tracker: Tracker, t: float, rates: TiltRates) -> tuple:
    """What the controller sees of the vehicle at ``t`` (s, when it was measured): pose and
    twist (x, y and the horizontal velocity from the plan at t, open loop; roll and pitch
    rates from the tilt's filtered derivative, yaw rate from the gyro) and the measurement
    (attitude, depth, gyro yaw rate, accelerometer's specific force)."""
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
    lost and disarm); each command computed on the ``CommandLoop``'s thread at the measured
    time; return (schedule, samples, the loop)."""
    samples: list[dict] = []
    timer = CommandLoop(station, len(plan.t), 1.0 / tracker.dt)
    rates = TiltRates()
    latency = tracker.settings.latency_s  # the samples are timed when they were measured

    def sample() -> None:
        rates.update(station.state["telemetry"]["vehicle_ms"] / 1000.0,  # the vehicle's clock
                     *_attitude_depth(station, 0.0))
        if timer.started is not None:
            o = station.state["orientation"]
            samples.append({"t": time.monotonic() - timer.started - latency,
                            "roll": o["roll"], "pitch": o["pitch"], "yaw": o["yaw"],
                            "depth": o.get("depth"), "truth": station.state["truth"]})

    station.on_telemetry.append(sample)
    delay = latency + tracker.settings.jitter_s
    await _hold(station, plan)
    restarts = station.estimator.restarts
    last = [-1]

    def step(k: int, now: float) -> tuple[int, ...] | None:
        if not _still_flying(station, timer, restarts, now, delay):
            return None
        index = max(last[0] + 1, min(int(now / tracker.dt), len(plan.t) - 1))
        last[0] = index
        seen = max(0.0, now - measurement_age(station, tracker.settings.latency_s))
        pose, twist, measured = _seen(station, tracker, seen, rates)
        if lost := _lost_attitude(tracker.plan.pose(seen)[:3, :3], seen, pose[:3, :3]):
            timer.stopped_why = lost
            return None
        u = tracker.command(index, seen, pose, twist, measured)
        powers, _ = tracker.powers(u)
        return tuple(int(v) for v in powers)

    station.mission_started(time.monotonic() + 0.05)
    await _fly(station, timer, step)
    station.on_telemetry.remove(sample)
    return plan, samples, timer


def _lost_attitude(planned: np.ndarray, t: float, estimated: np.ndarray) -> str:
    """Why the flight stops at ``t`` (s, when the attitude was measured): the ``estimated``
    attitude (rotation matrix, body to world) beyond LOST_ATTITUDE_DEG off the ``planned``
    one (a capsizing vehicle, under commands that assume it is near its plan, is driven
    further off: the closed loop's, and the open loop's plan powers); "" while it is not."""
    angle = math.degrees(float(se3.attitude_angle(planned, estimated)))
    if angle <= LOST_ATTITUDE_DEG:
        return ""
    return (f"the estimated attitude {angle:.0f} deg off the plan at {t:.2f} s (beyond "
            f"{LOST_ATTITUDE_DEG:g} deg): control lost, flight stopped, motors off")


async def _hold(station: Station, plan: Schedule) -> None:
    """Heartbeats (motors off: the vehicle held still at its start, by hand or, virtual, by
    the simulator until its first command) at least MIN_HOLD_S and until the estimator has
    calibrated the gyro (InputError after CALIBRATION_WAIT_S); heading: the plan's start."""
    began = time.monotonic()
    station.mission_state("calibrating the gyro (hold the vehicle still)")
    while not station.stopped:
        held = time.monotonic() - began
        if held >= MIN_HOLD_S and station.estimator.calibrated:
            break
        if held > CALIBRATION_WAIT_S:
            raise InputError(f"mission fly: the gyro is not calibrated after "
                             f"{CALIBRATION_WAIT_S:g} s of telemetry (is it arriving?)")
        await station.link.send(p.Heartbeat(station.now_ms()))
        await asyncio.sleep(1.0 / COMMAND_HZ)
    station.estimator.start_heading(float(plan.plan_euler[0, 2]))


def start_mismatch(station: Station, plan: Schedule) -> str | None:
    """Where the vehicle is off the mission's start, in one line, or None: its depth (depth
    sensor), roll and pitch (accelerometer) against the plan's first pose; from a virtual
    vehicle (Truth frames) also its horizontal position and yaw."""
    o, truth = station.state["orientation"], station.state["truth"]
    if o is None:
        return "no telemetry from the vehicle"
    x, y, z = (float(v) + 0.0 for v in plan.plan_position[0])  # + 0.0: no "-0" printed
    roll, pitch, yaw = (round(float(v), 6) + 0.0 for v in plan.plan_euler[0])
    off = []
    if o.get("depth") is not None and abs(o["depth"] - z) > START_DEPTH_M:
        off.append(f"depth {o['depth']:.2f} m (start {z:.2f} m)")
    for name, seen, want in (("roll", o["roll"], roll), ("pitch", o["pitch"], pitch)):
        if abs(_wrap(seen - want)) > START_ANGLE_DEG:
            off.append(f"{name} {seen:.1f} deg (start {want:.1f})")
    if truth is not None:
        if math.hypot(truth["x"] - x, truth["y"] - y) > START_POSITION_M:
            off.append(f"position {truth['x']:.2f}, {truth['y']:.2f} m (start {x:.2f}, "
                       f"{y:.2f})")
        if abs(_wrap(truth["yaw"] - yaw)) > START_ANGLE_DEG:
            off.append(f"yaw {truth['yaw']:.1f} deg (start {yaw:.1f})")
    if not off:
        return None
    return (f"the vehicle is off the mission's start: {'; '.join(off)} (tolerance "
            f"{START_DEPTH_M:g} m, {START_ANGLE_DEG:g} deg): bring it there (virtual: "
            f"vehicle-sim --start {x:g},{y:g},{z:g},{roll:g},{pitch:g},{yaw:g})")


def _wrap(angle: float) -> float:
    return (angle + 180.0) % 360.0 - 180.0


def compare(plan: Schedule, samples: list[dict], folder: Path, flown: str = "open loop") -> dict:
    """Write flight.csv and flight.png (planned against measured, titled with how it was
    ``flown``); return the errors."""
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
    _figure(t, planned, measured, rows[7:] if have_truth else None, folder / "flight.png",
            flown)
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
        source = ("truth (the link sends the vehicle's true pose; used for these errors only, "
                  "never by the controller)")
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
                                   _num(np.max(att)), "depth_m": _num(
                                       np.nanmax(dep) if np.isfinite(dep).any() else np.nan)},
            "measured_from": source}


def _num(value: float) -> float | None:
    return None if not np.isfinite(value) else float(value)


def _figure(t, planned, measured, position, path: Path, flown: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from geoauv.sensing.estimator import break_at_wraps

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
    fig.suptitle(f"Mission flown {flown}: planned against measured")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _min_span(ax, span: float) -> None:
    """At least ``span`` on the y axis: round-off (1e-16) is not drawn as a curve."""
    low, high = ax.get_ylim()
    if high - low < span:
        mid = 0.5 * (low + high)
        ax.set_ylim(mid - span / 2, mid + span / 2)
