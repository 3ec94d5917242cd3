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

from geoauv.errors import InputError
from geoauv.station.log import say

FLUSH_S = 1.0
NUMBER, INTEGER, BOOL, TEXT = ({"type": "number"}, {"type": "integer"}, {"type": "boolean"},
                               {"type": "string"})
SCHEMAS = {
    "/telemetry": {"gyro_deg_s": NUMBER, "accel": {"type": "array", "items": INTEGER},
                   "battery_mv": INTEGER, "vehicle_ms": INTEGER, "echo_ms": INTEGER,
                   "powers": {"type": "array", "items": INTEGER}, "maneuver": INTEGER,
                   "watchdog": BOOL, "pressure_pa": INTEGER},
    "/orientation": {"roll": NUMBER, "pitch": NUMBER, "yaw": NUMBER, "roll_thesis": NUMBER,
                     "pitch_thesis": NUMBER, "calibrated": BOOL, "gyro_bias": NUMBER,
                     "depth": {"type": ["number", "null"]}},
    "/truth": {"x": NUMBER, "y": NUMBER, "z": NUMBER, "roll": NUMBER, "pitch": NUMBER,
               "yaw": NUMBER},
    "/command": {"kind": TEXT, "maneuver": INTEGER, "name": TEXT,
                 "powers": {"type": "array", "items": INTEGER}, "tone_hz": NUMBER,
                 "sent_ms": INTEGER},
    "/event": {"code": INTEGER, "name": TEXT, "value": INTEGER},
    "/link": {"state": TEXT, "round_trip_ms": NUMBER, "frames": INTEGER, "bad": INTEGER,
              "lost": INTEGER},
}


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
            raise InputError(f"--record {path}: exists; choose another file or add --force to "
                             "replace it")
        replacing = self.path.exists()
        self._target = (self.path.with_name(f".{self.path.name}.partial") if replacing
                        else self.path)
        self._made = _missing_parents(self._target)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = self._target.open("wb" if replacing else "xb")
        except OSError as exc:
            self._remove_made()
            raise InputError(f"--record {path}: cannot write: {exc.strerror}") from None
        self._writer = Writer(self._file, compression=CompressionType.NONE)
        self._writer.start(profile="", library="geoauv")
        self._channels = {}
        for topic, fields in SCHEMAS.items():
            schema = {"type": "object", "title": topic.strip("/"), "properties": fields}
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


class _Scan:
    """What reading a recording found: messages recovered, damaged byte ranges."""

    def __init__(self) -> None:
        self.messages = 0
        self.damaged: list[tuple[int, int]] = []  # (first byte, end byte) of damaged records
        self.finished = False  # the file's footer was reached

    def report(self, path: Path) -> str:
        """One line on the damage found."""
        parts = [f"damaged at bytes {a}-{b}" for a, b in self.damaged[:3]]
        if len(self.damaged) > 3:
            parts.append(f"{len(self.damaged) - 3} more damaged places")
        return (f"{path}: {'; '.join(parts)} (of {path.stat().st_size}); recovered "
                f"{self.messages} messages")


def read_log(path: str | Path, salvage: bool = False) -> Iterator[tuple[str, int, dict]]:
    """(topic, log time ns, message) in file order.

    Each chunk's CRC is checked; a damaged chunk is skipped and reading goes on with the next.
    A torn tail (the file as a crash leaves it) ends the messages silently. Damage raises
    ``RecordingDamaged`` at the end, naming what was recovered and the byte ranges, unless
    ``salvage``: then it is one warning line on stderr."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such recording")
    scan = _Scan()
    yield from _scan(path, scan)
    problem = scan.report(path) if scan.damaged else None
    if problem and salvage:
        say("log", f"warning: {problem} (--salvage: using them)")
    elif problem:
        raise RecordingDamaged(f"{problem}; add --salvage to use what was recovered")


def _scan(path: Path, scan: _Scan) -> Iterator[tuple[str, int, dict]]:
    from mcap.records import Channel, Chunk, Footer, Message
    from mcap.stream_reader import StreamReader, breakup_chunk

    topics: dict[int, str] = {}
    with path.open("rb") as handle:
        reader = StreamReader(handle, skip_magic=False, emit_chunks=True)
        start = handle.tell()
        try:
            for record in reader.records:
                end = handle.tell()
                if isinstance(record, Chunk):
                    try:
                        records = breakup_chunk(record, validate_crc=True)
                    except Exception:  # noqa: BLE001 - any damage inside the chunk
                        scan.damaged.append((start, end))
                        records = []
                else:
                    records = [record]
                for item in records:
                    if isinstance(item, Channel):
                        topics[item.id] = item.topic
                    elif isinstance(item, Message) and item.channel_id in topics:
                        try:
                            data = json.loads(item.data)
                        except ValueError:
                            scan.damaged.append((start, end))
                            continue
                        scan.messages += 1
                        yield topics[item.channel_id], item.log_time, data
                    elif isinstance(item, Footer):
                        scan.finished = True
                start = end
        except Exception as exc:  # noqa: BLE001 - torn or damaged record framing: stop here
            if not topics and not _was_finished(path):
                raise InputError(f"{path}: not an MCAP recording ({exc})") from None
            if not scan.finished and _was_finished(path):  # not a torn tail: damage
                scan.damaged.append((start, path.stat().st_size))


def _was_finished(path: Path) -> bool:
    """The file ends with MCAP's closing magic: it was finished, so records that cannot be
    read are damage (a crash leaves a file torn after its last flush, without the magic)."""
    with path.open("rb") as handle:
        handle.seek(max(0, path.stat().st_size - 8))
        return handle.read() == b"\x89MCAP0\r\n"


def export_csv(path: str | Path, folder: str | Path, salvage: bool = False) -> list[Path]:
    """One CSV per topic (``time_s`` since the first message, ``wall_time`` the UTC clock of
    the recording (ISO 8601), then the fields, lists split). Nothing is written from a damaged
    recording unless ``salvage``."""
    rows: dict[str, list[tuple[int, dict]]] = {}
    for topic, stamp, data in read_log(path, salvage):
        rows.setdefault(topic, []).append((stamp, data))
    if not rows:
        raise InputError(f"{path}: the recording holds no messages")
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {folder}: cannot create the folder ({exc.strerror}): "
                         "expected a folder path you can write to") from None
    start = min(items[0][0] for items in rows.values())
    written = []
    for topic, items in rows.items():
        flat = [_flatten(d) for _, d in items]
        header = list(dict.fromkeys(k for row in flat for k in row))
        target = folder / f"{topic.strip('/')}.csv"
        with target.open("w", newline="", encoding="utf-8") as handle:
            out = csv.writer(handle)
            out.writerow(["time_s", "wall_time", *header])
            for (stamp, _), row in zip(items, flat, strict=True):
                out.writerow([f"{(stamp - start) / 1e9:.6f}", wall_time(stamp),
                              *(row.get(k, "") for k in header)])
        written.append(target)
    return written


def wall_time(stamp_ns: int) -> str:
    """A log time (ns since the Unix epoch) as UTC ISO 8601 with microseconds."""
    from datetime import UTC, datetime

    return datetime.fromtimestamp(stamp_ns / 1e9, UTC).isoformat(timespec="microseconds")


def _flatten(data: dict) -> dict:
    out = {}
    for key, value in data.items():
        if isinstance(value, list):
            out.update({f"{key}_{k}": v for k, v in enumerate(value)})
        else:
            out[key] = value
    return out
