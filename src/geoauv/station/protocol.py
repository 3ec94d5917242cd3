"""The station-vehicle byte protocol (docs/protocol.md).

A frame is ``A5 5A | type | seq | length | payload | crc16`` with the CRC-16/CCITT-FALSE
(polynomial 0x1021, initial 0xFFFF; ``binascii.crc_hqx``) of type..payload, little-endian.
All multi-byte fields are little-endian. ``FrameDecoder`` takes bytes in any chunks, returns
whole valid frames and counts and drops everything else (bad CRC, unknown type, wrong length,
garbage between frames), resynchronising on the next ``A5 5A``.
"""

from __future__ import annotations

import binascii
import math
import struct
import threading
from dataclasses import dataclass, field

from geoauv.errors import InputError

SYNC = b"\xa5\x5a"
HEADER = 5  # sync (2), type, seq, length
MAX_PAYLOAD = 64
NO_MANEUVER = 255


@dataclass(frozen=True)
class Heartbeat:
    """Station -> vehicle: still here (keeps the watchdog from firing)."""

    sent_ms: int  # station clock (ms, mod 2^32)


@dataclass(frozen=True)
class Maneuver:
    """Station -> vehicle: run maneuver ``index`` of the maneuver map (255: neutral)."""

    index: int
    sent_ms: int


@dataclass(frozen=True)
class Powers:
    """Station -> vehicle: NXT power (-100..100) per motor, in the vehicle file's order: six
    in a 0x03 frame (the LAUV's, as the brick reads it), any other count up to
    :data:`MAX_MOTORS` in a 0x07 frame that carries the count."""

    powers: tuple[int, ...]
    sent_ms: int


@dataclass(frozen=True)
class Tone:
    """Station -> vehicle: play a tone (Hz, ms) through the brick."""

    frequency_hz: int
    duration_ms: int
    sent_ms: int


@dataclass(frozen=True)
class Stop:
    """Station -> vehicle: all motors off now."""

    sent_ms: int


@dataclass(frozen=True)
class Claim:
    """Station -> vehicle: this connection takes over command (the virtual LAUV's TCP port,
    where several stations may be connected; a vehicle with one radio link ignores it)."""

    sent_ms: int


@dataclass(frozen=True)
class Telemetry:
    """Vehicle -> station, 100 Hz: raw HiTechnic readings and the vehicle's state.

    gyro in deg/s (sent in 0.1 deg/s), accelerometer in counts (200 = 1 g), battery in mV,
    vehicle time in ms; ``echo_ms`` is the ``sent_ms`` of the last valid command (the
    station's round-trip clock); ``powers`` the motor powers applied now (six: a 0x10 frame;
    another count: 0x13, which carries it); ``pressure_pa`` the depth sensor's absolute
    pressure in Pa (uint32; 0: the vehicle has no depth sensor).
    """

    gyro_deg_s: float
    accel: tuple[int, int, int]
    battery_mv: int
    vehicle_ms: int
    echo_ms: int
    powers: tuple[int, ...]
    maneuver: int
    watchdog: bool
    pressure_pa: int = 0


@dataclass(frozen=True)
class Event:
    """Vehicle -> station: something happened (``code`` in EVENT_NAMES)."""

    code: int
    vehicle_ms: int
    value: int = 0


@dataclass(frozen=True)
class Truth:
    """Virtual vehicle -> station: the true pose (m, deg zyx), for comparison only."""

    pose: tuple[float, float, float, float, float, float]
    vehicle_ms: int


EVENT_NAMES = {1: "watchdog: motors stopped", 2: "tone played", 3: "commands resumed",
               4: "command expired: motors stopped"}
MOTORS = 6  # motor powers of the LAUV's frames (0x03, 0x10), which the brick's program reads
MAX_MOTORS = 16  # of the wide frames (0x07, 0x13): a vehicle file's most thrusters


def carried(vehicle):
    """``vehicle`` (a :class:`geoauv.vehicle.Vehicle`) if the link protocol carries its motors
    (one power per thruster: six in the LAUV's frames, up to MAX_MOTORS in the wide ones),
    else one line before any link, page or recording is opened."""
    if len(vehicle.thrusters) > MAX_MOTORS:
        raise InputError(f"{len(vehicle.thrusters)} thrusters: expected at most {MAX_MOTORS} "
                         f"(the link protocol carries up to {MAX_MOTORS} motor powers, "
                         "docs/protocol.md)", source=f"vehicle {vehicle.path or vehicle.name}")
    return vehicle

# type code, class, struct format of the payload (after the fields' conversion)
_SPEC: dict[int, tuple[type, str]] = {
    0x01: (Heartbeat, "<I"),
    0x02: (Maneuver, "<BI"),
    0x03: (Powers, f"<{MOTORS}bI"),
    0x04: (Tone, "<HHI"),
    0x05: (Stop, "<I"),
    0x06: (Claim, "<I"),
    0x10: (Telemetry, f"<h3hHII{MOTORS}bBBI"),
    0x11: (Event, "<BIH"),
    0x12: (Truth, "<6fI"),
}
# The wide frames: the same messages for a vehicle with another number of motors (the
# BlueROV2 Heavy's eight), a u8 count before MAX_MOTORS slots (unused: 0). Kept apart from
# _SPEC, which firmware/gen_protocol.py writes into the brick's header: the LAUV's program
# never sees them (it would drop them as an unknown type).
_WIDE: dict[int, tuple[type, str]] = {
    0x07: (Powers, f"<B{MAX_MOTORS}bI"),
    0x13: (Telemetry, f"<h3hHIIB{MAX_MOTORS}bBBI"),
}
_WIDE_CODE = {cls: code for code, (cls, _) in _WIDE.items()}
_CODE = {cls: code for code, (cls, _) in _SPEC.items()}
Message = Heartbeat | Maneuver | Powers | Tone | Stop | Claim | Telemetry | Event | Truth
COMMANDS = (Maneuver, Powers, Tone, Stop)  # what only the commanding station may send


# What a sensor can report (docs/protocol.md, "Plausible values"): the HiTechnic
# accelerometer's 10-bit counts, the gyro's raw range, the MS5837-30BA's 0-30 bar, NXT powers;
# the virtual vehicle's true pose finite, angles in degrees.
ACCEL_MAX_COUNTS = 512
GYRO_MAX_DEG_S = 1023.0
PRESSURE_MAX_PA = 3.0e6
POWER_MAX = 100
TRUTH_MAX_M = 1.0e4
TRUTH_MAX_DEG = 360.0


def implausible(msg: Message) -> str | None:
    """Why a vehicle's message holds a value no sensor gives (non-finite or out of range),
    naming the field and the value, or None when it is plausible."""
    if isinstance(msg, Telemetry):
        checks = [("gyro_deg_s", msg.gyro_deg_s, GYRO_MAX_DEG_S)]
        checks += [(f"accel[{k}]", v, ACCEL_MAX_COUNTS) for k, v in enumerate(msg.accel)]
        checks += [(f"powers[{k}]", v, POWER_MAX) for k, v in enumerate(msg.powers)]
        for name, value, limit in checks:
            if not (math.isfinite(value) and abs(value) <= limit):
                return f"Telemetry {name} = {value!r}: expected within +-{limit:g}"
        if not 0 <= msg.pressure_pa <= PRESSURE_MAX_PA:
            return (f"Telemetry pressure_pa = {msg.pressure_pa!r}: expected "
                    f"0..{PRESSURE_MAX_PA:g}")
    elif isinstance(msg, Truth):
        for k, value in enumerate(msg.pose):
            limit = TRUTH_MAX_M if k < 3 else TRUTH_MAX_DEG
            if not (math.isfinite(value) and abs(value) <= limit):
                return f"Truth pose[{k}] = {value!r}: expected within +-{limit:g}"
    return None


def padded(powers: tuple[int, ...]) -> tuple[int, ...]:
    """A vehicle's motor powers as a frame carries them: fewer than six padded with zeros
    (the LAUV's frames: unused motors 0), six or more as they are."""
    return tuple(powers) + (0,) * (MOTORS - len(powers))


def _wide(msg: Message) -> bool:
    """Does ``msg`` need a wide frame (a motor count other than six)?"""
    return isinstance(msg, Powers | Telemetry) and len(msg.powers) != MOTORS


def _slots(powers: tuple[int, ...]) -> tuple[int, ...]:
    """The count and MAX_MOTORS slots of a wide frame."""
    if len(powers) > MAX_MOTORS:
        raise ValueError(f"{len(powers)} motor powers: expected at most {MAX_MOTORS}")
    return (len(powers), *powers, *(0,) * (MAX_MOTORS - len(powers)))


def _fields(msg: Message) -> tuple:
    wide = _wide(msg)
    if isinstance(msg, Powers):
        return (*(_slots(msg.powers) if wide else msg.powers), msg.sent_ms)
    if isinstance(msg, Telemetry):
        return (round(msg.gyro_deg_s * 10), *msg.accel, msg.battery_mv, msg.vehicle_ms,
                msg.echo_ms, *(_slots(msg.powers) if wide else msg.powers), msg.maneuver,
                int(msg.watchdog), msg.pressure_pa)
    if isinstance(msg, Truth):
        return (*msg.pose, msg.vehicle_ms)
    return tuple(getattr(msg, f) for f in msg.__dataclass_fields__)


def _build_wide(cls: type, values: tuple) -> Message | None:
    """A wide frame's message (None when its count is beyond MAX_MOTORS or is six: a frame
    no encoder writes)."""
    if cls is Powers:
        count = values[0]
        if count > MAX_MOTORS or count == MOTORS:
            return None
        return Powers(tuple(values[1:1 + count]), values[1 + MAX_MOTORS])
    count = values[7]
    if count > MAX_MOTORS or count == MOTORS:
        return None
    rest = values[8 + MAX_MOTORS:]
    return Telemetry(values[0] / 10.0, tuple(values[1:4]), values[4], values[5], values[6],
                     tuple(values[8:8 + count]), rest[0], bool(rest[1]), rest[2])


def _build(cls: type, values: tuple) -> Message:
    if cls is Powers:
        return Powers(tuple(values[:MOTORS]), values[MOTORS])
    if cls is Telemetry:
        return Telemetry(values[0] / 10.0, tuple(values[1:4]), values[4], values[5], values[6],
                         tuple(values[7:7 + MOTORS]), values[7 + MOTORS],
                         bool(values[8 + MOTORS]), values[9 + MOTORS])
    if cls is Truth:
        return Truth(tuple(values[:6]), values[6])
    return cls(*values)


def encode(msg: Message, seq: int) -> bytes:
    """One frame carrying ``msg`` with sequence number ``seq`` (mod 256)."""
    code = _WIDE_CODE[type(msg)] if _wide(msg) else _CODE[type(msg)]
    fmt = (_WIDE if code in _WIDE else _SPEC)[code][1]
    try:
        payload = struct.pack(fmt, *_fields(msg))
    except struct.error as exc:
        raise ValueError(f"{type(msg).__name__}: field out of range: {exc}") from None
    body = bytes((code, seq & 0xFF, len(payload))) + payload
    return SYNC + body + struct.pack("<H", binascii.crc_hqx(body, 0xFFFF))


@dataclass
class FrameDecoder:
    """Incremental decoder: ``feed(data)`` returns the (seq, message) pairs completed.

    ``bad`` counts dropped frames (CRC, type or length wrong), ``skipped`` bytes discarded
    while hunting for a frame start, ``lost`` sequence numbers missing between valid frames.
    """

    bad: int = 0
    skipped: int = 0
    lost: int = 0
    frames: int = 0
    _buffer: bytearray = field(default_factory=bytearray)
    _last_seq: int | None = None

    def feed(self, data: bytes) -> list[tuple[int, Message]]:
        self._buffer += data
        out = []
        while True:
            start = self._buffer.find(SYNC)
            if start < 0:
                keep = 1 if self._buffer.endswith(SYNC[:1]) else 0
                self.skipped += len(self._buffer) - keep
                del self._buffer[:len(self._buffer) - keep]
                return out
            self.skipped += start
            del self._buffer[:start]
            if len(self._buffer) < HEADER:
                return out
            kind, seq, length = self._buffer[2], self._buffer[3], self._buffer[4]
            spec = _SPEC.get(kind) or _WIDE.get(kind)
            if spec is None or length != struct.calcsize(spec[1]):
                self._drop()
                continue
            end = HEADER + length + 2
            if len(self._buffer) < end:
                return out
            body = bytes(self._buffer[2:HEADER + length])
            (crc,) = struct.unpack_from("<H", self._buffer, HEADER + length)
            if crc != binascii.crc_hqx(body, 0xFFFF):
                self._drop()
                continue
            cls, fmt = spec
            values = struct.unpack(fmt, body[3:])
            message = _build_wide(cls, values) if kind in _WIDE else _build(cls, values)
            if message is None:
                self._drop()
                continue
            del self._buffer[:end]
            self._count(seq)
            out.append((seq, message))

    def restart(self) -> None:
        """A new connection: forget the partial frame and the last sequence number (the
        counters go on)."""
        self._buffer.clear()
        self._last_seq = None

    def _drop(self) -> None:
        """A bad frame: discard its sync bytes and hunt for the next one."""
        self.bad += 1
        del self._buffer[:2]

    def _count(self, seq: int) -> None:
        if self._last_seq is not None:
            self.lost += (seq - self._last_seq - 1) % 256
        self._last_seq = seq
        self.frames += 1


class Sequencer:
    """Sequence numbers 0..255 for one direction of a link (thread-safe: mission fly's
    command thread and the event loop frame messages on the same link)."""

    def __init__(self) -> None:
        self.next = 0
        self._lock = threading.Lock()

    def frame(self, msg: Message) -> bytes:
        with self._lock:
            data = encode(msg, self.next)
            self.next = (self.next + 1) % 256
        return data
