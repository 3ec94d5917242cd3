"""Standard JSON (RFC 8259) for everything geoauv writes: summaries, ``--json`` output, the
station's pages and recordings. Python's ``json`` writes ``NaN`` and ``Infinity`` by default,
which no standard reader (a browser's ``JSON.parse``, ``jq``) accepts; here a non-finite
number becomes ``null`` instead (e.g. an infinite terminal speed on an undamped axis)."""

from __future__ import annotations

import json
import math
from pathlib import Path


def finite(value: object) -> object:
    """``value`` (JSON-like: dicts, lists, tuples, numbers, text) with every non-finite float
    replaced by None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite(v) for v in value]
    return value


def dumps(data: object, indent: int | None = None) -> str:
    """``data`` as standard JSON text, non-finite numbers as null."""
    try:
        return json.dumps(data, indent=indent, allow_nan=False)
    except ValueError:  # a NaN or an infinity somewhere: rare, so looked for only then
        return json.dumps(finite(data), indent=indent, allow_nan=False)


def write_json(path: Path, data: object) -> None:
    """Write ``data`` to ``path`` as indented standard JSON ending in a newline (the
    ``summary.json`` of every results folder, written inside its staging folder)."""
    path.write_text(dumps(data, indent=2) + "\n")
