"""The virtual LAUV: full dynamics in real time, HiTechnic sensors, the watchdog.

``VirtualVehicle`` is the vehicle without the network: ``handle(msg, now)`` takes a command,
``advance(dt)`` integrates eq. (2.2) (classical RK4 on geoauv.simulate's right-hand side,
1 ms sub-steps) under the thrust the motor powers give through each motor's thrust curve, and
``telemetry(now)`` reads the simulated sensors. ``serve`` puts it behind a TCP port speaking
docs/protocol.md at 100 Hz (``geoauv vehicle-sim --listen``).

Sensors (body axes x fore, y starboard, z keel): the HiTechnic gyro measures the yaw rate Ω3 in
deg/s with a bias and white noise; the accelerometer measures the specific force
f = dv/dt − g in counts, 200 = 1 g, clipped to ±200 (at rest and level it reads z = −200);
the depth sensor the absolute pressure p = p_surface + ρ g z (Pa), with noise, quantised to its
resolution and clipped to its range.
The model has no free surface: at depth 0 the vehicle stops rising (upward velocity removed).
Until the first command arrives the vehicle is held still at its start pose, as a person holds
the real one in the water until the station takes over (the gyro calibrates meanwhile).
"""

from __future__ import annotations

import asyncio
import bisect
import contextlib
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from geoauv import se3
from geoauv.errors import InputError
from geoauv.sensing.models import TELEMETRY_HZ, SensorModel, specific_force
from geoauv.simulate import make_rhs
from geoauv.station import protocol as p
from geoauv.station.executor import CommandExecutor
from geoauv.station.log import say
from geoauv.station.maneuvers import ManeuverMap
from geoauv.vehicle import Vehicle

SUBSTEP_S = 0.001
MAX_LAG_S = 0.05  # a serving loop further behind its ticks skips them (_stall)


class VirtualVehicle(CommandExecutor):
    """The simulated vehicle's state, actuators, sensors and watchdog (no I/O)."""

    def __init__(self, vehicle: Vehicle, maneuvers: ManeuverMap,
                 start: tuple[float, ...] = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0),
                 sensors: SensorModel | None = None) -> None:
        """``start``: pose at rest (m, deg zyx; z is depth)."""
        super().__init__(vehicle, maneuvers)
        self.sensors = sensors or SensorModel()
        self.state = np.zeros(13)
        self.state[:3] = start[:3]
        self.state[3:7] = se3.euler_to_quat(np.radians(start[3:6]))
        self.clock = 0.0  # vehicle time (s)
        self.held = True  # held still at the start pose (by hand) until the first command
        self.events: list[p.Event] = []
        self.tones: list[tuple[float, int]] = []
        self._thrust = np.zeros(6)
        self._rhs = make_rhs(vehicle, lambda t: self._thrust)
        self._accel = np.zeros(3)
        self._pending: list[tuple[float, p.Message]] = []

    # -- commands (CommandExecutor) -------------------------------------------------------
    def handle(self, msg: p.Message) -> None:
        """A valid message: executed now; the first command (maneuver, powers, tone, stop;
        not a heartbeat) releases the held vehicle."""
        super().handle(msg)
        if isinstance(msg, p.COMMANDS):
            self.held = False

    def _now(self) -> float:
        return self.clock

    def _play(self, frequency: int, duration_ms: int) -> None:
        self.tones.append((self.clock, frequency))

    def _apply(self, powers: tuple[int, ...]) -> None:
        thrust = np.array([np.interp(pw, t.motor.curve_power, t.motor.curve_thrust)
                           for pw, t in zip(powers, self.vehicle.thrusters, strict=True)])
        self._thrust = tuple((self.vehicle.thruster_matrix @ thrust).tolist())

    def _event(self, code: int, value: int) -> None:
        self.events.append(p.Event(code, int(self.clock * 1000) & 0xFFFFFFFF, value))

    # -- physics ---------------------------------------------------------------------------
    def schedule(self, msg: p.Message, at: float) -> None:
        """A command that arrived at vehicle time ``at`` (s), applied by ``advance`` at its
        1 ms sub-step rather than at the next 10 ms tick (no tick jitter on command timing);
        kept in the order of ``at`` (a link's jitter may reorder arrivals)."""
        bisect.insort(self._pending, (at, msg), key=lambda entry: entry[0])

    def advance(self, dt: float) -> None:
        """Integrate the dynamics for dt seconds; fire the watchdog when commands stop."""
        steps = max(1, math.ceil(dt / SUBSTEP_S - 1e-9))
        h = dt / steps
        y = self.state
        for k in range(steps):
            while self._pending and self._pending[0][0] <= self.clock + k * h + 1e-12:
                self.state = y
                self.handle(self._pending.pop(0)[1])
            if self.held:
                continue
            k1 = np.array(self._rhs(0.0, y))
            k2 = np.array(self._rhs(0.0, y + 0.5 * h * k1))
            k3 = np.array(self._rhs(0.0, y + 0.5 * h * k2))
            k4 = np.array(self._rhs(0.0, y + h * k3))
            y = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            y[3:7] /= np.linalg.norm(y[3:7])
            y = self._surface(y)
        self.state = y
        self._accel = np.array(self._rhs(0.0, y))[7:10]
        self.clock += dt
        while self._pending and self._pending[0][0] <= self.clock:
            self.handle(self._pending.pop(0)[1])
        self.check_watchdog()

    @staticmethod
    def _surface(y: np.ndarray) -> np.ndarray:
        if y[2] >= 0.0:
            return y
        rot = se3.quat_to_matrix(y[3:7])
        v = rot @ y[7:10]
        v[2] = max(v[2], 0.0)
        y = y.copy()
        y[2] = 0.0
        y[7:10] = rot.T @ v
        return y

    # -- sensors ---------------------------------------------------------------------------
    @property
    def euler_deg(self) -> np.ndarray:
        return np.degrees(se3.quat_to_euler(self.state[3:7]))

    def telemetry(self) -> p.Telemetry:
        s = self.sensors
        gyro = math.degrees(self.state[12]) + s.gyro_bias + s.gyro_noise * s.rng.standard_normal()
        accel = s.accel_counts(specific_force(self.state, self._accel))
        battery = int(s.battery_mv - s.battery_sag_mv * sum(abs(v) for v in self.powers))
        return p.Telemetry(gyro_deg_s=round(gyro, 1), accel=accel, battery_mv=battery,
                           vehicle_ms=int(self.clock * 1000) & 0xFFFFFFFF, echo_ms=self.echo_ms,
                           powers=p.padded(tuple(self.powers)),
                           maneuver=self.maneuver, watchdog=self.watchdog,
                           pressure_pa=s.pressure_pa(float(self.state[2])))

    def truth(self) -> p.Truth:
        pose = tuple(float(v) for v in (*self.state[:3], *self.euler_deg))
        return p.Truth(pose, int(self.clock * 1000) & 0xFFFFFFFF)


@dataclass(frozen=True)
class LinkDelay:
    """What the virtual link adds, as ``mission run`` simulates it (control/flight.py):
    every frame reaches the station ``latency_s`` late (rounded to the 10 ms telemetry tick),
    so a command is computed from a measurement at least that old; every Powers command
    takes effect a random ``[0, jitter_s]`` after its arrival (uniform, from ``seed``), the
    previous powers held meanwhile."""

    latency_s: float = 0.0
    jitter_s: float = 0.0
    seed: int = 0


class Connections:
    """The stations connected to the virtual vehicle's port: who commands, who watches.

    One connection commands at a time (docs/protocol.md, "Several connections"): the first to
    send a command when none commands, or one that sends Claim. The others' commands and
    heartbeats are dropped (counted), except Stop, which anyone may send."""

    def __init__(self) -> None:
        self.writers: set[asyncio.StreamWriter] = set()
        self.commander: asyncio.StreamWriter | None = None
        self.ignored = 0

    def admit(self, writer: asyncio.StreamWriter, msg: p.Message) -> bool:
        """Whether ``msg`` from ``writer`` reaches the vehicle."""
        if isinstance(msg, p.Claim) or (self.commander is None and isinstance(msg, p.COMMANDS)):
            if self.commander is not writer:
                self.commander = writer
                say("vehicle-sim", f"{_peer(writer)} commands"
                    f"{' (took over)' if isinstance(msg, p.Claim) else ''}")
            return False if isinstance(msg, p.Claim) else True
        if writer is self.commander or isinstance(msg, p.Stop):
            return True
        self.ignored += 1
        return False

    def leave(self, writer: asyncio.StreamWriter) -> None:
        self.writers.discard(writer)
        if writer is self.commander:
            self.commander = None
            say("vehicle-sim", f"{_peer(writer)} (commanding) disconnected")


def _peer(writer: asyncio.StreamWriter) -> str:
    peer = writer.get_extra_info("peername")
    return f"{peer[0]}:{peer[1]}" if peer else "a station"


async def serve(sim: VirtualVehicle, host: str, port: int,
                ready: Callable[[int], None] | None = None,
                on_frame: Callable[[int, p.Message], None] | None = None,
                connections: Connections | None = None, delay: LinkDelay | None = None
                ) -> None:
    """Serve the virtual vehicle on TCP, in real time, until cancelled (after a stall the
    vehicle's time resumes where it stopped, see :func:`_stall`).

    Every connection has its own frame decoder; ``Connections`` decides who commands.
    ``ready(port)`` is called once listening; ``on_frame(seq, msg)`` for every valid frame
    received (benchmarks); ``delay``: the link's latency and jitter (:class:`LinkDelay`).
    """
    conns = connections or Connections()
    delay = delay or LinkDelay()
    out = p.Sequencer()
    tick_wall = time.monotonic()  # wall time at which the simulation clock was sim.clock
    rng = np.random.default_rng(delay.seed)

    def arrival(msg: p.Message) -> float:
        late = rng.uniform(0.0, delay.jitter_s) if delay.jitter_s and isinstance(
            msg, p.Powers) else 0.0
        return sim.clock + time.monotonic() - tick_wall + late

    async def client(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        conns.writers.add(writer)
        decoder = p.FrameDecoder()
        try:
            while data := await reader.read(4096):
                for seq, msg in decoder.feed(data):
                    if on_frame:
                        on_frame(seq, msg)
                    if conns.admit(writer, msg):
                        sim.schedule(msg, arrival(msg))
        except (ConnectionError, asyncio.CancelledError):  # gone, or the server shuts down
            pass
        finally:
            conns.leave(writer)
            writer.close()

    server = await asyncio.start_server(client, host, port)
    if ready:
        ready(server.sockets[0].getsockname()[1])
    period = 1.0 / TELEMETRY_HZ
    start = time.monotonic()
    ticks = 0
    late = round(delay.latency_s / period)  # ticks a frame waits before it is sent
    waiting: deque[bytes] = deque()
    try:
        async with server:
            while True:
                ticks += 1
                start += _stall(start + ticks * period)
                await asyncio.sleep(max(0.0, start + ticks * period - time.monotonic()))
                sim.advance(period)
                tick_wall = time.monotonic()
                frames = [out.frame(sim.telemetry()), out.frame(sim.truth())]
                frames += [out.frame(e) for e in sim.events]
                sim.events.clear()
                waiting.append(b"".join(frames))
                if len(waiting) <= late:
                    continue
                sent = waiting.popleft()
                for writer in list(conns.writers):
                    if not writer.is_closing():
                        writer.write(sent)
    finally:
        for writer in list(conns.writers):
            writer.close()


def _stall(due: float) -> float:
    """Seconds the serving loop is behind its tick due at ``due`` (monotonic s) beyond
    ``MAX_LAG_S``, else 0: the time vehicle time skips rather than races to catch up.

    A stalled process (the first compile of the dynamics, a loaded machine) would otherwise run
    the missed ticks back to back, vehicle time faster than the wall clock, and the watchdog
    would stop the motors on commands the stall kept it from reading in time.
    """
    lag = time.monotonic() - due
    return lag if lag > MAX_LAG_S else 0.0


def run_virtual(sim: VirtualVehicle, host: str, port: int,
                ready: Callable[[int], None] | None = None,
                delay: LinkDelay | None = None) -> None:
    """Serve ``sim`` (:func:`serve`) until SIGINT or SIGTERM; a port that cannot be bound is
    one line (:class:`geoauv.errors.InputError`)."""
    from geoauv.station.server import until_signalled

    async def main() -> None:
        server = asyncio.ensure_future(serve(sim, host, port, ready, delay=delay))
        stop = asyncio.ensure_future(until_signalled())
        await asyncio.wait([server, stop], return_when=asyncio.FIRST_COMPLETED)
        for task in (server, stop):
            task.cancel()
        await asyncio.gather(server, stop, return_exceptions=True)
        if server.done() and not server.cancelled() and server.exception():
            raise server.exception()

    with contextlib.suppress(KeyboardInterrupt):
        try:
            asyncio.run(main())
        except OSError as exc:
            raise InputError(exc.strerror or str(exc)) from None
