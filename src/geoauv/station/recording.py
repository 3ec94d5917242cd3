"""Session recordings in MCAP with JSON schemas (readable by Foxglove), and their export.

Every message of a session is written as it happens on a topic (``/telemetry``,
``/orientation``, ``/truth``, ``/command``, ``/event``, ``/link``) with log time in ns since the
Unix epoch. The writer finishes its chunk and flushes the file at least once a second, so a
crash or a power loss loses at most the last second; ``read_log`` reads such a truncated file
up to its last whole record.

Files the run did not create are never deleted or truncated: an existing recording is refused
unless ``force``, and then the new one is written beside it and replaces it only once it holds
a message. Damage is reported: ``read_log`` checks every chunk's CRC, skips a damaged chunk
and goes on with the next, and says how much it recovered and where the damage is
(``RecordingDamaged`` unless ``salvage``).
"""

from __future__ import annotations

import csv
import json
import os
import time
from collections.abc import Iterator
from pathlib import Path

from mcap.writer import CompressionType, Writer

from geoauv.errors import GeoauvError, InputError, escaped
from geoauv.readers import loads_json
from geoauv.station.log import say

FLUSH_S = 1.0
# The schema of each topic geoauv records (JSON Schema, stored in the file for Foxglove), with
# the bounds a message must keep to be read back (check_message): numbers finite and at most
# 1e9 in size, the link's integers in their wire ranges, lists of the protocol's lengths.
NUMBER = {"type": "number", "minimum": -1e9, "maximum": 1e9}
INTEGER = {"type": "integer", "minimum": -2**63, "maximum": 2**64 - 1}
UINT32 = {"type": "integer", "minimum": 0, "maximum": 2**32 - 1}
POWER = {"type": "integer", "minimum": -100, "maximum": 100}
INT16 = {"type": "integer", "minimum": -2**15, "maximum": 2**15 - 1}
BOOL, TEXT = {"type": "boolean"}, {"type": "string", "maxLength": 1000}
POWERS = {"type": "array", "items": POWER, "minItems": 1, "maxItems": 16}
SCHEMAS = {
    "/telemetry": {"gyro_deg_s": NUMBER,
                   "accel": {"type": "array", "items": INT16, "minItems": 3, "maxItems": 3},
                   "battery_mv": UINT32, "vehicle_ms": UINT32, "echo_ms": UINT32,
                   "powers": POWERS, "maneuver": UINT32, "watchdog": BOOL,
                   "pressure_pa": UINT32},
    "/orientation": {"roll": NUMBER, "pitch": NUMBER, "yaw": NUMBER, "roll_thesis": NUMBER,
                     "pitch_thesis": NUMBER, "calibrated": BOOL, "gyro_bias": NUMBER,
                     "depth": {**NUMBER, "type": ["number", "null"]}},
    "/truth": {"x": NUMBER, "y": NUMBER, "z": NUMBER, "roll": NUMBER, "pitch": NUMBER,
               "yaw": NUMBER},
    "/command": {"kind": TEXT, "maneuver": INTEGER, "name": TEXT, "powers": POWERS,
                 "tone_hz": NUMBER, "sent_ms": UINT32},
    "/event": {"code": UINT32, "name": TEXT, "value": INTEGER},
    "/link": {"state": TEXT, "rate_hz": NUMBER, "frames": INTEGER, "bad": INTEGER,
              "lost": INTEGER, "round_trip_ms": {**NUMBER, "type": ["number", "null"]},
              "round_trip_p95_ms": {**NUMBER, "type": ["number", "null"]}},
}
# The fields each reader needs (replay plays /telemetry, /truth and /event; identify reads
# /telemetry); the others may be absent (older recordings have no pressure_pa).
REQUIRED = {"/telemetry": ("gyro_deg_s", "accel", "battery_mv", "vehicle_ms", "echo_ms",
                           "powers", "maneuver", "watchdog"),
            "/truth": ("x", "y", "z", "roll", "pitch", "yaw"), "/event": ("code",),
            "/orientation": (), "/command": ("kind",), "/link": ("state",)}
# The CSV file of each topic, named by the program (never from the recording's data).
EXPORT_NAMES = {topic: f"{topic.strip('/')}.csv" for topic in SCHEMAS}


class RecordingDamaged(InputError):
    """A recording with damage in it (the message says what was recovered and where)."""


def _missing_parents(path: Path) -> list[Path]:
    """The folders above ``path`` that do not exist yet, deepest first."""
    return [d for d in path.parents if not d.exists()]


class Recorder:
    """Writes a session to an MCAP file as it happens.

    A new file is created exclusively; an existing one is refused unless ``force``, and then
    the session goes to a hidden file beside it that replaces it on ``close`` only when it
    holds a message (a failed run leaves the old recording as it was)."""

    def __init__(self, path: str | Path, force: bool = False) -> None:
        self.path = Path(path)
        if self.path.exists() and not force:
            raise InputError("exists; choose another file or set force to replace it",
                             field="record", value=path, mentions=("force",))
        replacing = self.path.exists()
        self._target = (self.path.with_name(f".{self.path.name}.partial") if replacing
                        else self.path)
        self._made = _missing_parents(self._target)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = self._target.open("wb" if replacing else "xb")
        except OSError as exc:
            self._remove_made()
            raise InputError(f"cannot write: {exc.strerror}", field="record", value=path) from None
        self._writer = Writer(self._file, compression=CompressionType.NONE)
        self._writer.start(profile="", library="geoauv")
        self._channels = {}
        for topic, fields in SCHEMAS.items():
            schema = {"type": "object", "title": topic.strip("/"),
                      "properties": {k: _stored(v) for k, v in fields.items()}}
            sid = self._writer.register_schema(topic.strip("/"), "jsonschema",
                                               json.dumps(schema).encode())
            self._channels[topic] = self._writer.register_channel(topic, "json", sid)
        self._flushed = time.monotonic()
        self.count = 0

    def write(self, topic: str, data: dict, t_ns: int | None = None) -> None:
        stamp = time.time_ns() if t_ns is None else t_ns
        self._writer.add_message(self._channels[topic], stamp, json.dumps(data).encode(), stamp,
                                 self.count)
        self.count += 1
        if time.monotonic() - self._flushed >= FLUSH_S:
            self.flush()

    def flush(self) -> None:
        """Finish the chunk, write it, and push it to the disk."""
        self._writer.flush()
        os.fsync(self._file.fileno())
        self._flushed = time.monotonic()

    def close(self) -> None:
        """Finish the file; a replacing session takes the target's place if it recorded."""
        if self._file.closed:
            return
        self._writer.finish()
        self._file.close()
        if self._target != self.path and self.count:
            os.replace(self._target, self.path)

    def discard_if_empty(self) -> None:
        """Close, and delete what this run created when nothing was recorded (the link never
        opened, say): its file and the folders it made; never a file it did not create."""
        self.close()
        if self.count == 0:
            self._target.unlink(missing_ok=True)
            self._remove_made()

    def _remove_made(self) -> None:
        for folder in self._made:
            try:
                folder.rmdir()
            except OSError:  # not empty (someone else wrote there) or gone
                return


def _stored(schema: dict) -> dict:
    """A field's schema as the file stores it for Foxglove: its type (the bounds are the
    reader's, ``check_message``)."""
    return ({"type": "array", "items": _stored(schema["items"])} if schema["type"] == "array"
            else {"type": schema["type"]})


class _Scan:
    """What reading a recording found: messages recovered, damaged byte ranges."""

    def __init__(self) -> None:
        self.messages = 0
        self.damaged: list[tuple[int, int, str]] = []  # (first byte, end byte, what)
        self.finished = False  # the file's footer was reached
        self.inflated = 0  # bytes of decompressed chunks so far

    def report(self, path: Path) -> str:
        """One line on the damage found."""
        parts = [f"damaged at bytes {a}-{b}{f' ({what})' if what else ''}"
                 for a, b, what in self.damaged[:3]]
        if len(self.damaged) > 3:
            parts.append(f"{len(self.damaged) - 3} more damaged places")
        return (f"{path}: {'; '.join(parts)} (of {path.stat().st_size}); recovered "
                f"{self.messages} messages")


def read_log(path: str | Path, salvage: bool = False) -> Iterator[tuple[str, int, dict]]:
    """(topic, log time ns, message) in file order.

    Each chunk's CRC is checked; a damaged chunk is skipped and reading goes on with the next;
    the message indexes are checked against their chunks. A torn tail (the file as a crash
    leaves it) ends the messages silently. Damage raises ``RecordingDamaged`` at the end,
    naming what was recovered and the byte ranges, unless ``salvage``: then it is one warning
    line on stderr. Chunks are decompressed within :func:`chunk_ceiling` (a compression bomb
    is refused at once, ``InputError``), and every message of a topic geoauv records is
    checked against its schema (:func:`check_message`)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such recording")
    scan = _Scan()
    yield from _scan(path, scan)
    problem = scan.report(path) if scan.damaged else None
    if problem and salvage:
        say("log", f"warning: {problem} (--salvage: using them)")
    elif problem:
        raise RecordingDamaged(f"{problem}; set salvage to use what was recovered",
                               mentions=("salvage",))


def _scan(path: Path, scan: _Scan) -> Iterator[tuple[str, int, dict]]:
    from mcap.exceptions import RecordLengthLimitExceeded
    from mcap.records import Channel, Chunk, ChunkIndex, Footer, Message, MessageIndex
    from mcap.stream_reader import StreamReader

    topics: dict[int, str] = {}
    chunks: dict[int, dict[int, set[tuple[int, int]]]] = {}  # start -> channel -> messages
    last: tuple[int, dict[int, set[tuple[int, int]]]] | None = None  # the chunk just read
    first_stamp: list[int] = []
    ceiling = chunk_ceiling()
    with path.open("rb") as handle:
        reader = StreamReader(handle, skip_magic=False, emit_chunks=True,
                              record_size_limit=ceiling + 2**20)
        start = handle.tell()
        try:
            for record in reader.records:
                end = handle.tell()
                records: list = [record]
                if isinstance(record, Chunk):
                    records, last = _open_chunk(record, path, start, scan, ceiling), None
                    chunks.setdefault(start, {})  # a chunk index may point here, damaged or not
                    if records is None:
                        scan.damaged.append((start, end, "chunk"))
                        records = []
                    else:
                        last = (start, _message_places(records))
                        chunks[start] = last[1]
                elif isinstance(record, MessageIndex):
                    if last is not None and not _indexed(record, last[1]):
                        scan.damaged.append((start, end, "message index"))
                elif isinstance(record, ChunkIndex) and not _chunk_indexed(record, chunks):
                    scan.damaged.append((start, end, "chunk index"))
                for item in records:
                    if isinstance(item, tuple):  # (offset in the chunk, Message)
                        item = item[1]
                    if isinstance(item, Channel):
                        topics[item.id] = item.topic
                    elif isinstance(item, Message) and item.channel_id in topics:
                        topic = topics[item.channel_id]
                        first_stamp = first_stamp or [item.log_time]
                        where = (f"message {scan.messages + 1} ({escaped(topic)}, t = "
                                 f"{(item.log_time - first_stamp[0]) / 1e9:.3f} s)")
                        data = loads_json(item.data, f"{path}: {where}", InputError)
                        check_message(topic, data, path, where)
                        scan.messages += 1
                        yield topic, item.log_time, data
                    elif isinstance(item, Footer):
                        scan.finished = True
                start = end
        except RecordLengthLimitExceeded as exc:
            raise InputError(f"{path}: record at byte {start}: {exc.length} bytes: expected "
                             f"records of at most {_mib(ceiling)} (the chunk ceiling, "
                             f"{CEILING_VARIABLE})") from None
        except GeoauvError:
            raise
        except Exception as exc:  # noqa: BLE001 - torn or damaged record framing: stop here
            if not topics and not _was_finished(path):
                raise InputError(f"{path}: not an MCAP recording ({exc})") from None
            if not scan.finished and _was_finished(path):  # not a torn tail: damage
                scan.damaged.append((start, path.stat().st_size, ""))


# The most a chunk of a recording may hold decompressed (geoauv writes chunks of about 1 MiB):
# a chunk that declares or reaches more is refused at once, a compression bomb. The whole
# recording may hold at most CEILING_TOTAL_FACTOR times as much.
CEILING_VARIABLE = "GEOAUV_MAX_CHUNK_MB"
DEFAULT_CEILING_MB = 32
CEILING_TOTAL_FACTOR = 64


def chunk_ceiling() -> int:
    """Bytes a chunk may hold decompressed: $GEOAUV_MAX_CHUNK_MB MiB (default 32)."""
    text = os.environ.get(CEILING_VARIABLE, str(DEFAULT_CEILING_MB))
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 1 <= value <= 4096:
        raise InputError(f"{CEILING_VARIABLE}={text!r}: expected a number of MiB in [1, 4096]")
    return int(value * 2**20)


def _open_chunk(chunk, path: Path, start: int, scan: _Scan, ceiling: int) -> list | None:
    """The records of a chunk as (offset, record), decompressed within ``ceiling``; None
    when the chunk is damaged (CRC, sizes, framing)."""
    import dataclasses
    import zlib

    from mcap.stream_reader import breakup_chunk

    where = f"{path}: chunk at byte {start}"
    expected = (f"expected chunks of at most {_mib(ceiling)} decompressed (a compression "
                f"bomb otherwise; {CEILING_VARIABLE} raises the ceiling)")
    if chunk.uncompressed_size > ceiling:
        raise InputError(f"{where}: declares {chunk.uncompressed_size} bytes: {expected}")
    try:
        data = _inflate(chunk.compression, chunk.data, ceiling)
    except _TooLarge:
        raise InputError(f"{where}: decompresses to more than {_mib(ceiling)}: "
                         f"{expected}") from None
    except Exception:  # noqa: BLE001 - a damaged or unknown compressed stream
        return None
    scan.inflated += len(data)
    if scan.inflated > CEILING_TOTAL_FACTOR * ceiling:
        raise InputError(f"{where}: the chunks so far decompress to {scan.inflated} bytes: "
                         f"expected a recording of at most {_mib(CEILING_TOTAL_FACTOR * ceiling)} "
                         f"decompressed ({CEILING_TOTAL_FACTOR} x {CEILING_VARIABLE})")
    if len(data) != chunk.uncompressed_size or (
            chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc):
        return None
    try:
        records = breakup_chunk(dataclasses.replace(chunk, compression="", data=data))
    except Exception:  # noqa: BLE001 - damaged framing inside the chunk
        return None
    return list(zip(_record_offsets(data), records, strict=False))


class _TooLarge(Exception):
    """Decompression went beyond the ceiling."""


def _inflate(compression: str, data: bytes, ceiling: int) -> bytes | bytearray:
    """Decompress ``data``, never holding more than ``ceiling`` + 1 bytes of output."""
    if compression == "":
        out = data
    elif compression == "zstd":
        import zstandard

        window = 1 << max(10, min(31, (ceiling - 1).bit_length()))
        reader = zstandard.ZstdDecompressor(max_window_size=window).stream_reader(
            data, read_across_frames=True)
        out = bytearray()  # grown in place: the peak is the output, not twice it
        while len(out) <= ceiling:
            part = reader.read(min(2**20, ceiling + 1 - len(out)))
            if not part:
                break
            out += part
    elif compression == "lz4":
        import lz4.frame

        parts, size, rest = [], 0, data
        while rest and size <= ceiling:
            decompressor = lz4.frame.LZ4FrameDecompressor()
            parts.append(decompressor.decompress(rest, max_length=ceiling + 1 - size))
            size += len(parts[-1])
            if not decompressor.eof:
                if size > ceiling:
                    break
                raise ValueError("truncated lz4 frame")
            rest = decompressor.unused_data
        out = b"".join(parts)
    else:
        raise ValueError(f"unknown compression {compression!r}")
    if len(out) > ceiling:
        raise _TooLarge
    return out


def _record_offsets(data: bytes) -> Iterator[int]:
    """The offset of each record in a chunk's decompressed records (opcode, u64 length)."""
    offset = 0
    while offset + 9 <= len(data):
        yield offset
        offset += 9 + int.from_bytes(data[offset + 1:offset + 9], "little")


def _message_places(records: list) -> dict[int, set[tuple[int, int]]]:
    """channel -> {(log time, offset)} of the messages of an opened chunk."""
    from mcap.records import Message

    places: dict[int, set[tuple[int, int]]] = {}
    for offset, item in records:
        if isinstance(item, Message):
            places.setdefault(item.channel_id, set()).add((item.log_time, offset))
    return places


def _indexed(index, places: dict[int, set[tuple[int, int]]]) -> bool:
    """A message index lists exactly the messages of its channel in the chunk before it."""
    return set(map(tuple, index.records)) == places.get(index.channel_id, set())


def _chunk_indexed(index, chunks: dict[int, dict]) -> bool:
    """A chunk index points at the start of a chunk the file holds."""
    return index.chunk_start_offset in chunks


def check_message(topic: str, data: object, path: Path, where: str) -> None:
    """A message of a topic geoauv records has its schema's fields, types and ranges: a JSON
    object; the fields of ``REQUIRED``; numbers finite within their bounds, integers whole,
    lists of the stated length. Other topics and fields are left to the reader (never
    exported)."""
    if topic not in SCHEMAS:
        return
    if not isinstance(data, dict):
        raise InputError(f"{path}: {where}: {_shown(data)}: expected a JSON object")
    for key in REQUIRED[topic]:
        if key not in data:
            raise InputError(f"{path}: {where}: missing field '{key}': expected "
                             f"{_expected(SCHEMAS[topic][key])}")
    for key, schema in SCHEMAS[topic].items():
        if key in data and not _fits(data[key], schema):
            raise InputError(f"{path}: {where}: field '{key}' = {_shown(data[key])}: expected "
                             f"{_expected(schema)}")


def _fits(value: object, schema: dict) -> bool:
    kinds = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
    if value is None:
        return "null" in kinds
    if "array" in kinds:
        return (isinstance(value, list)
                and schema.get("minItems", 0) <= len(value) <= schema["maxItems"]
                and all(_fits(v, schema["items"]) for v in value))
    if "string" in kinds:
        return isinstance(value, str) and len(value) <= schema["maxLength"]
    if "boolean" in kinds:
        return isinstance(value, bool)
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    if "integer" in kinds and not isinstance(value, int):
        return False
    return schema["minimum"] <= value <= schema["maximum"]


def _expected(schema: dict) -> str:
    kinds = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
    if "array" in kinds:
        size = schema.get("minItems", 1)
        count = str(size) if size == schema["maxItems"] else f"{size} to {schema['maxItems']}"
        return f"a list of {count} items, each {_expected(schema['items'])}"
    if "string" in kinds:
        return f"a string of at most {schema['maxLength']} characters"
    if "boolean" in kinds:
        return "true or false"
    kind = "an integer" if "integer" in kinds else "a number"
    null = " or null" if "null" in kinds else ""
    low, high = (v if isinstance(v, int) else f"{v:g}"
                 for v in (schema["minimum"], schema["maximum"]))
    return f"{kind} in [{low}, {high}]{null}"


def _shown(value: object) -> str:
    text = repr(value)
    return escaped(text if len(text) <= 60 else text[:60] + "...")


def _mib(size: int) -> str:
    return f"{size / 2**20:g} MiB"


def _was_finished(path: Path) -> bool:
    """The file ends with MCAP's closing magic: it was finished, so records that cannot be
    read are damage (a crash leaves a file torn after its last flush, without the magic)."""
    with path.open("rb") as handle:
        handle.seek(max(0, path.stat().st_size - 8))
        return handle.read() == b"\x89MCAP0\r\n"


def export_csv(path: str | Path, folder: str | Path, salvage: bool = False) -> list[Path]:
    """One CSV per topic geoauv records, named by the program (``EXPORT_NAMES``: telemetry.csv
    ...; other topics are skipped with one warning line), with ``time_s`` since the first
    message, ``wall_time`` the UTC clock of the recording (ISO 8601), then the topic's schema
    fields, lists split (``accel_0`` ...). ``folder`` is checked before the recording is read,
    the files are staged and moved in only when all are written (``OutputFolder``): a failed
    export leaves the folder as it was. Nothing is written from a damaged recording unless
    ``salvage``."""
    from geoauv.output import OutputFolder

    output = OutputFolder(folder)  # checked before the reading
    rows: dict[str, list[tuple[int, dict]]] = {}
    skipped: dict[str, int] = {}
    for topic, stamp, data in read_log(path, salvage):
        if topic in EXPORT_NAMES:
            rows.setdefault(topic, []).append((stamp, data))
        else:
            skipped[topic] = skipped.get(topic, 0) + 1
    if skipped:
        names = ", ".join(escaped(repr(t)) for t in sorted(skipped)[:3])
        more = ", ..." if len(skipped) > 3 else ""
        say("log", f"warning: {path}: skipped {sum(skipped.values())} messages on "
            f"{len(skipped)} topic(s) geoauv does not record ({names}{more})")
    if not rows:
        raise InputError(f"{path}: the recording holds no messages on geoauv's topics "
                         f"({', '.join(EXPORT_NAMES)})")
    start = min(items[0][0] for items in rows.values())
    with output as stage:
        for topic, items in rows.items():
            _write_topic(stage / EXPORT_NAMES[topic], topic, items, start)
    return output.written


def _write_topic(target: Path, topic: str, items: list[tuple[int, dict]], start: int) -> None:
    """One topic's CSV: its schema's fields in order, a list field as one column per item."""
    header = []
    for key, schema in SCHEMAS[topic].items():
        if schema.get("type") == "array":
            size = max((len(d[key]) for _, d in items if isinstance(d.get(key), list)),
                       default=0)
            header += [(key, k) for k in range(size)]
        elif any(key in d for _, d in items):
            header.append((key, None))
    with target.open("w", newline="", encoding="utf-8") as handle:
        out = csv.writer(handle)
        out.writerow(["time_s", "wall_time", *(k if i is None else f"{k}_{i}" for k, i in header)])
        for stamp, data in items:
            out.writerow([f"{(stamp - start) / 1e9:.6f}", wall_time(stamp),
                          *(_cell(data, key, index) for key, index in header)])


def _cell(data: dict, key: str, index: int | None) -> object:
    value = data.get(key, "")
    if index is not None:
        return value[index] if isinstance(value, list) and index < len(value) else ""
    return "" if value is None else value


def wall_time(stamp_ns: int) -> str:
    """A log time (ns since the Unix epoch) as UTC ISO 8601 with microseconds."""
    from datetime import UTC, datetime

    return datetime.fromtimestamp(stamp_ns / 1e9, UTC).isoformat(timespec="microseconds")
