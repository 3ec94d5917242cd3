"""Generated TOML files for bad-input tests and the CLI fuzz (benchmarks/fuzz_cli.py): a tiny
writer (numbers, strings, bools, lists, tables) and the paths to every number of a document."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    return "[" + ", ".join(_value(x) for x in v) + "]"


def _key(key: str) -> str:
    """A bare key, or a quoted one where it holds other characters ("metric.m1")."""
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def _is_tables(value) -> bool:
    return isinstance(value, list) and bool(value) and isinstance(value[0], dict)


def to_toml(data: dict, name: str = "", header: str = "") -> str:
    """TOML text of ``data``: plain keys first, then sub-tables and arrays of tables."""
    lines = [header] if header else []
    lines += [f"{_key(key)} = {_value(value)}" for key, value in data.items()
              if not isinstance(value, dict) and not _is_tables(value)]
    for key, value in data.items():
        if isinstance(value, dict):
            lines.append(to_toml(value, f"{name}{_key(key)}.", f"[{name}{_key(key)}]"))
        elif _is_tables(value):
            lines += [to_toml(item, f"{name}{_key(key)}.", f"[[{name}{_key(key)}]]")
                      for item in value]
    return "\n".join(lines)


def write_toml(path: Path, data: dict) -> Path:
    path.write_text(to_toml(data) + "\n")
    return path


def numeric_leaves(data, path=()):
    """Paths to every number in a parsed TOML document (list elements included)."""
    if isinstance(data, dict):
        for k, v in data.items():
            yield from numeric_leaves(v, (*path, k))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            yield from numeric_leaves(v, (*path, i))
    elif isinstance(data, int | float) and not isinstance(data, bool):
        yield path


def replaced(data, path, value):
    """A deep copy of ``data`` with the leaf at ``path`` set to ``value``."""
    copy = json.loads(json.dumps(data))
    node = copy
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return copy
