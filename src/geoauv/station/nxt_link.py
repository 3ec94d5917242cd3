"""Direct link to the LAUV's NXT brick through nxt-python (USB or Bluetooth).

No program runs on the brick: the station drives it with NXT direct commands. The XL motors
are on motor ports (``port = "B"``, ``"C"`` in the vehicle file), the four RCX motors on the
Mindsensors MTRMX-Nx multiplexer (``"mux:1"`` .. ``"mux:4"``) on a sensor port, the HiTechnic
gyro (analog) and accelerometer (I2C) on two more. A thread polls the sensors as fast as the
link allows (about 100 Hz on USB) and turns them into the same Telemetry the radio link
carries; the watchdog runs here (no command for 0.5 s: motors off, an event).

A direct command that fails (USB unplugged, Bluetooth out of range) is the link's loss
(loss.LossReporting): one "closed" event, commands dropped until ``reopen`` finds the brick
again (a brick handed in, as the tests' fake one, is reused) and sets its motors to zero.
The brick itself has no watchdog in this mode: unplugged, it keeps the last powers it got.

nxt-python is GPL-3.0 and an optional extra (``pip install 'geoauv[nxt]'``); it is imported
only when an ``nxt://`` link is opened (docs/station.md, "Licence").
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time
from urllib.parse import urlsplit

from geoauv.errors import GeoauvError, InputError
from geoauv.station import protocol as p
from geoauv.station.executor import CommandExecutor
from geoauv.station.loss import LossReporting
from geoauv.station.maneuvers import ManeuverMap, load_map
from geoauv.station.nxt_hardware import (
    ACCEL_PORT,
    GYRO_PORT,
    GYRO_ZERO,
    MUX_I2C,
    MUX_PORT,
    MUX_REGISTERS,
    mux_command,
)
from geoauv.vehicle import Vehicle


def _mux_class():
    from nxt.sensor.digital import BaseDigitalSensor

    class MotorMux(BaseDigitalSensor):
        """Mindsensors MTRMX-Nx: four RCX motors on one sensor port (I2C)."""

        I2C_DEV = MUX_I2C
        I2C_ADDRESS = BaseDigitalSensor.I2C_ADDRESS | {
            f"motor{k}": (reg, "BB") for k, reg in MUX_REGISTERS.items()}

        def set_power(self, motor: int, power: int) -> None:
            self.write_value(f"motor{motor}", mux_command(power))

    return MotorMux


class NxtLink(CommandExecutor, LossReporting):
    """Station-side driver of the brick, with the Link interface of ``links``."""

    def __init__(self, url: str, vehicle: Vehicle | None = None,
                 maneuvers: ManeuverMap | None = None, brick=None, gyro_port: int = GYRO_PORT,
                 accel_port: int = ACCEL_PORT, mux_port: int = MUX_PORT) -> None:
        self.url = url
        vehicle = vehicle or Vehicle.load("lauv")
        super().__init__(vehicle, maneuvers or load_map(vehicle=vehicle))
        self.decoder = p.FrameDecoder()  # counters only: no framing on this link
        self._brick, self._given = brick, brick is not None  # given: reused on reopen
        self._ports = (gyro_port, accel_port, mux_port)
        self.incoming: asyncio.Queue[p.Message] = asyncio.Queue()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._applied: tuple[int, ...] | None = None
        self._start = time.monotonic()

    async def open(self) -> None:
        if not self._given:
            self._brick = await asyncio.to_thread(self._find)
        try:
            await asyncio.to_thread(self._setup)
        except GeoauvError:
            raise
        except Exception as exc:  # noqa: BLE001 - nxt-python and USB raise several kinds
            raise InputError(f"the brick does not answer: {exc}",
                             field="link", value=self.url) from None
        self._stop = threading.Event()
        threading.Thread(target=self._poll, args=(self._stop, self._opened()),
                         daemon=True).start()

    def _find(self):
        try:
            import nxt.locator
        except ImportError:
            raise InputError("nxt-python is not installed (pip install "
                             "'geoauv[nxt]'; it is GPL-3.0, see docs/station.md)",
                             field="link", value=self.url) from None
        parts = urlsplit(self.url)
        options = {"usb": parts.netloc == "usb", "bluetooth": parts.netloc == "bluetooth",
                   "device": False}
        if parts.netloc not in ("usb", "bluetooth"):
            raise InputError("expected nxt://usb or nxt://bluetooth[/ADDR]",
                             field="link", value=self.url)
        address = parts.path.strip("/") or None
        try:
            return nxt.locator.find(host=address, **options)
        except Exception as exc:  # noqa: BLE001 - nxt-python raises several kinds
            raise InputError(f"no NXT brick found: {exc}", field="link", value=self.url) from None

    def _setup(self) -> None:
        import nxt.motor
        import nxt.sensor
        import nxt.sensor.hitechnic as ht

        gyro, accel, mux = (nxt.sensor.Port(k - 1) for k in self._ports)  # S1 is 0
        self._gyro = ht.Gyro(self._brick, gyro)
        self._accel = ht.Accelerometer(self._brick, accel, check_compatible=False)
        self._mux = _mux_class()(self._brick, mux, check_compatible=False)
        self._motors = {}
        for k, t in enumerate(self.vehicle.thrusters):
            if t.port.startswith("mux:"):
                self._motors[k] = ("mux", int(t.port[4:]))
            elif t.port in ("A", "B", "C"):
                self._motors[k] = ("out", self._brick.get_motor(nxt.motor.Port[t.port]))
            else:
                raise InputError(f"{self.vehicle.path}: thruster {t.name}: port {t.port!r}: "
                                 "expected A, B, C or mux:1..mux:4 for an NXT link")
        self._applied = None  # a brick found again may run anything: write the zeros
        self._neutral()

    def _apply(self, powers: tuple[int, ...]) -> None:
        """Powers to the motor ports and the multiplexer (only when they change: each I2C
        write costs a direct command)."""
        if powers == self._applied:
            return
        for k, power in enumerate(powers):
            kind, target = self._motors[k]
            if kind == "mux":
                self._mux.set_power(target, power)
            elif power:
                target.run(power)
            else:
                target.idle()
        self._applied = powers

    async def send(self, msg: p.Message) -> None:
        """Carry out a command on the brick; dropped (counted) while the link is down."""
        if not self.up:
            self.dropped += 1
            return
        generation = self._generation
        try:
            await asyncio.to_thread(self._command, msg)
        except Exception as exc:  # noqa: BLE001 - nxt-python and USB raise several kinds
            self._mark_lost(f"the brick stopped answering: {exc}", generation)

    def _command(self, msg: p.Message) -> None:
        with self._lock:
            self.handle(msg)

    def _play(self, frequency: int, duration_ms: int) -> None:
        self._brick.play_tone(frequency, duration_ms)

    def _now(self) -> float:
        return time.monotonic() - self._start

    def _now_ms(self) -> int:
        return int((time.monotonic() - self._start) * 1000) & 0xFFFFFFFF

    def _event(self, code: int, value: int) -> None:
        self._put(p.Event(code, self._now_ms(), value))

    def _put(self, msg: p.Message) -> None:
        """Queue a message for the station, from the polling thread."""
        with contextlib.suppress(RuntimeError):  # the loop closed: nobody listens
            self._loop.call_soon_threadsafe(self.incoming.put_nowait, msg)

    def _poll(self, stop: threading.Event, generation: int) -> None:
        battery, battery_at = 0, 0.0
        while not stop.is_set():
            began = time.monotonic()
            try:
                with self._lock:
                    if began - battery_at > 1.0:
                        battery, battery_at = self._brick.get_battery_level(), began
                    rate = self._gyro.get_sample() - GYRO_ZERO
                    a = self._accel.get_acceleration()
                    self.check_watchdog()
                    powers = tuple(self.powers) + (0,) * (p.MOTORS - len(self.powers))
                    tele = p.Telemetry(float(rate), (a.x, a.y, a.z), battery, self._now_ms(),
                                       self.echo_ms, powers, self.maneuver, self.watchdog)
            except Exception as exc:  # noqa: BLE001 - nxt-python and USB raise several kinds
                if not stop.is_set():
                    self._lost(f"the brick stopped answering: {exc}", generation)
                return
            if self._loop.is_closed():  # the station ended without closing the link
                return
            self._put(tele)
            time.sleep(max(0.0, 0.01 - (time.monotonic() - began)))

    async def receive(self) -> p.Message:
        return await self.incoming.get()

    async def close(self) -> None:
        """Stop polling and the motors (if the brick still answers); a brick that was found
        (not handed in) is released, so that ``reopen`` finds it again."""
        was_up, self.up = self.up, False
        self._stop.set()
        if self._brick is None or not hasattr(self, "_motors"):
            return
        with contextlib.suppress(Exception):  # a brick gone: nothing to stop
            if was_up:
                await asyncio.to_thread(self._apply, (0,) * len(self.powers))
            if not self._given:
                await asyncio.to_thread(self._brick.close)
