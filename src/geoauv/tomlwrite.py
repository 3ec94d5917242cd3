"""The one TOML writer of every file geoauv writes (plans, missions, vehicles).

A document is a plain ``dict``: keys map to numbers (Python or numpy scalars), strings,
booleans, lists of those (nested for matrices), sub-tables (``dict``) and arrays of tables
(a list of ``dict``). Numbers are written at full precision (``repr`` of the Python float),
so a file read back gives the same floats; non-finite numbers are refused (TOML's ``nan`` and
``inf`` would be read back, but no geoauv file may hold them). :class:`Commented` puts a
comment after a value; :class:`Table` puts comment lines above a table. Self-contained: it
imports nothing of geoauv, and its output is read by ``tomllib`` like any hand-written file.
"""

from __future__ import annotations

import json
import math
import numbers
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


@dataclass(frozen=True)
class Commented:
    """A value written with ``# comment`` after it on its line."""

    value: object
    comment: str


class Table(dict):
    """A table written with comment lines above its header (``comment``, one or more lines)."""

    def __init__(self, items: Mapping | None = None, comment: str = "") -> None:
        super().__init__(items or {})
        self.comment = comment


def dumps(document: Mapping, header: str = "") -> str:
    """TOML text of ``document``; ``header`` becomes comment lines at the top of the file."""
    lines = _comment_lines(header)
    body = _table(document, ())
    if lines and body and body[0] != "":
        lines.append("")
    return "\n".join(lines + body).strip("\n") + "\n"


def value_text(value: object) -> str:
    """One TOML value: a number, string, boolean or (nested) list of them."""
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        x = float(value)
        if not math.isfinite(x):
            raise ValueError(f"cannot write the non-finite number {x!r} to a geoauv file")
        return repr(x)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if hasattr(value, "tolist") and not isinstance(value, Sequence):  # numpy arrays
        return value_text(value.tolist())
    if isinstance(value, Sequence):
        return "[" + ", ".join(value_text(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} {value!r} as a TOML value")


def key_text(key: str) -> str:
    """A bare key, or a quoted one where it holds other characters (``"metric.m1"``)."""
    return key if _BARE_KEY.fullmatch(key) else json.dumps(key, ensure_ascii=False)


def _is_table_array(value: object) -> bool:
    return (isinstance(value, list) and bool(value)
            and all(isinstance(v, Mapping) for v in value))


def _comment_lines(text: str) -> list[str]:
    return [f"# {line}".rstrip() for line in text.splitlines()] if text else []


def _table(table: Mapping, path: tuple[str, ...]) -> list[str]:
    """Plain keys first, then sub-tables and arrays of tables (TOML's required order)."""
    lines = []
    for key, value in table.items():
        if isinstance(value, Mapping) or _is_table_array(value):
            continue
        if isinstance(value, Commented):
            lines.append(f"{key_text(key)} = {value_text(value.value)}  "
                         f"# {value.comment}".rstrip())
        else:
            lines.append(f"{key_text(key)} = {value_text(value)}")
    for key, value in table.items():
        name = (*path, key_text(key))
        if isinstance(value, Mapping):
            comment = _comment_lines(getattr(value, "comment", ""))
            only_tables = all(isinstance(v, Mapping) or _is_table_array(v)
                              for v in value.values())
            if comment or not only_tables or not value:  # [a] holding only [a.b]: implied
                lines += ["", *comment, f"[{'.'.join(name)}]"]
            lines += _table(value, name)
        elif _is_table_array(value):
            for item in value:
                lines += ["", *_comment_lines(getattr(item, "comment", "")),
                          f"[[{'.'.join(name)}]]"]
                lines += _table(item, name)
    return lines
