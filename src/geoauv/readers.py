"""Hardened reading of the text files geoauv is given: size, encoding, nesting, numbers.

Every TOML file (vehicle, mission, identification, uncertainty, obstacles, sensors, maneuver
map, pad profile), every CSV table (thrust tables, gyro records) and every JSON message of a
recording is read through this module, which refuses in one line, before any parsing where it
can:

- a file larger than its kind's ceiling (:data:`MAX_TOML_BYTES`, :data:`MAX_CSV_BYTES`), from
  its size on disk, and never reading more than the ceiling (a growing file or a device);
- text that is not UTF-8 (the line and the byte);
- tables, arrays or objects nested deeper than :data:`MAX_DEPTH` (Python's own recursion
  limit is never reached: its error was a 3000-line traceback);
- non-finite numbers anywhere in JSON (``NaN``, ``Infinity``, ``1e999``), named by their
  field.

The typed checks of single fields of TOML files (ranges, finiteness, types, missing and
unknown fields) are ``tomlread.Reader``'s, which names the field's expected range; those of
recorded messages ``station.recording.check_message``'s.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

from geoauv.errors import GeoauvError

MAX_TOML_BYTES = 4 * 2**20  # the largest shipped TOML file is a few kB
MAX_CSV_BYTES = 256 * 2**20  # a gyro record of hours at 1 kHz
MAX_DEPTH = 16  # tables/arrays within each other (geoauv's own files use 3)


def read_text(path: str | Path, limit: int, kind: str, error: type[GeoauvError]) -> str:
    """The UTF-8 text of ``path``, refused beyond ``limit`` bytes without reading further."""
    path = Path(path)
    try:
        with path.open("rb") as handle:
            data = handle.read(limit + 1)
    except OSError as exc:
        raise error(f"cannot read: {exc.strerror}", source=str(path)) from None
    if len(data) > limit:
        raise error(f"larger than {_size(limit)}: expected a {kind} of at most {_size(limit)}",
                    source=str(path))
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise error(f"line {line}: byte {exc.start} = {data[exc.start]:#04x}: not UTF-8 "
                    f"text: expected a {kind} in UTF-8", source=str(path)) from None


def read_toml(path: str | Path, error: type[GeoauvError], kind: str = "TOML file") -> dict:
    """Parse a TOML file: size, UTF-8, syntax, nesting and finite numbers checked."""
    text = read_text(path, MAX_TOML_BYTES, kind, error)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"not valid TOML: {exc}", source=str(path)) from None
    except RecursionError:
        raise error(f"nested deeper than {MAX_DEPTH} levels: expected a {kind} with tables "
                    f"and arrays at most {MAX_DEPTH} deep", source=str(path)) from None
    check_tree(data, str(path), error, kind, finite=False)
    return data


def loads_json(text: str | bytes, where: str, error: type[GeoauvError],
               kind: str = "JSON object") -> object:
    """Parse JSON: no NaN/Infinity, nesting at most :data:`MAX_DEPTH`."""
    try:
        data = json.loads(text, parse_constant=_no_constant)
    except RecursionError:
        raise error(f"nested deeper than {MAX_DEPTH} levels: expected a {kind}",
                    source=where) from None
    except (ValueError, UnicodeDecodeError) as exc:  # JSONDecodeError is a ValueError
        raise error(f"not valid JSON ({_clip(str(exc))}): expected a {kind}",
                    source=where) from None
    check_tree(data, where, error, kind)
    return data


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not a finite number")


def check_tree(data: object, where: str, error: type[GeoauvError], kind: str,
               finite: bool = True) -> None:
    """Refuse nesting deeper than :data:`MAX_DEPTH` and (``finite``) non-finite numbers,
    walked without recursion, so any depth is refused in one line."""
    stack: list[tuple[object, str, int]] = [(data, "", 0)]
    while stack:
        value, field, depth = stack.pop()
        if isinstance(value, dict | list):
            if depth >= MAX_DEPTH:
                raise error(f"field '{field}': nested deeper than {MAX_DEPTH} levels: "
                            f"expected a {kind} with tables and arrays at most {MAX_DEPTH} "
                            "deep", source=where)
            items = value.items() if isinstance(value, dict) else enumerate(value)
            for key, item in items:
                name = (f"{field}[{key}]" if isinstance(value, list)
                        else f"{field}.{key}" if field else str(key))
                stack.append((item, name, depth + 1))
        elif finite and isinstance(value, float) and not math.isfinite(value):
            raise error(f"field '{field}' = {value}: expected a finite number", source=where)


def _size(limit: int) -> str:
    return f"{limit / 2**20:g} MiB"


def _clip(text: str, length: int = 80) -> str:
    return text if len(text) <= length else text[:length] + "..."
