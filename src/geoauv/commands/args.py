"""Argument parsing shared by the sub-commands: the parser, checked numbers and vectors.

Every numeric option is declared with its :class:`~geoauv.ranges.Range` (``type=number(...)``),
so a value out of range, NaN or infinite is refused by the parser itself in one line naming
the option, the value and what was expected. Values that start with a minus sign
(``--thrust -0.8,-0.6,0,0,0,0``, ``--seed -1``) are read as values, not as options.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Callable

from geoauv.errors import InputError
from geoauv.jsontext import dumps
from geoauv.ranges import ANGLE_DEG, POSITION_M, Range
from geoauv.tomlread import resolve

# A negative number or a comma-separated vector that starts with one: "-1", "-.5", "-0.8,-0.6".
_NEGATIVE_VALUE = re.compile(r"^-\.?\d")


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line and exit code 2, and which reads
    ``-0.8,...`` as a value (no geoauv option starts with a digit)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_VALUE

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        raise SystemExit(2)

    def _get_values(self, action: argparse.Action, arg_strings: list[str]):
        """``--rtol=--`` gives the option the value "--", checked by its type like any other.
        Python 3.11's argparse drops a "--" from every option's values, so the option got []
        unchecked (a traceback, or a list taken as a tolerance)."""
        if action.option_strings and action.nargs is None and arg_strings == ["--"]:
            value = self._get_value(action, "--")
            self._check_value(action, value)
            return value
        return super()._get_values(action, arg_strings)


def add_vehicle_argument(parser: argparse.ArgumentParser) -> None:
    """The --vehicle option every command that needs a vehicle shares."""
    parser.add_argument("--vehicle", default="lauv", type=vehicle_ref,
                        help="shipped vehicle name or vehicle TOML file (default: lauv)")


def add_out_argument(parser: argparse.ArgumentParser, default: str) -> None:
    """--out DIR, optional: ``default`` (e.g. runs/<mission name>) is used and printed."""
    parser.add_argument("--out", metavar="DIR",
                        help=f"output folder (default {default}; the folder is printed)")


def default_out(name: str, prefix: str = "") -> str:
    """runs/<prefix><name>: the default output folder of a run of ``name`` (a mission name,
    or a file's stem)."""
    from pathlib import Path

    return str(Path("runs") / f"{prefix}{Path(name).stem or 'run'}")


def vehicle_ref(text: str) -> str:
    """An argparse ``type``: a shipped vehicle name or an existing vehicle file (returned as
    typed), so that ``--truth nope`` is refused naming the option."""
    try:
        resolve(text, "vehicles", "vehicle", InputError)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def number(rng: Range) -> Callable[[str], float]:
    """An argparse ``type``: a finite number inside ``rng`` (an int when ``rng.whole``)."""

    def read(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{text}': expected {rng.expected()}") from None
        if not rng.ok(value):
            raise argparse.ArgumentTypeError(f"'{text}': expected {rng.expected()}")
        return int(value) if rng.whole else value

    read.__name__ = "number"
    return read


def parse_floats(text: str, count: int | None, what: str,
                 rng: Range | None = None) -> list[float]:
    """Comma-separated finite numbers, e.g. ``0,0,1``; ``count`` of them when given, each
    inside ``rng`` when given."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise InputError(f"{what} = '{text}': expected comma-separated numbers") from None
    if count is not None and len(values) != count:
        raise InputError(f"{what} = '{text}': expected {count} comma-separated numbers")
    rng = rng or Range("")
    if not rng.all_ok(values):
        raise InputError(f"{what} = '{text}': expected {rng.expected(count or len(values))}")
    return values


def parse_indices(text: str, what: str, high: int = 1000) -> list[int]:
    """Comma-separated distinct whole numbers from 1 to ``high``, e.g. ``1,3,4,5,6``."""
    rng = Range("1-based", 1.0, float(high), whole=True)
    values = [int(v) for v in parse_floats(text, None, what, rng)]
    if len(set(values)) != len(values):
        raise InputError(f"{what} = '{text}': expected each number once")
    return values


def parse_pose(text: str, what: str) -> list[float]:
    """x,y,z,roll,pitch,yaw: metres (z down, not above the surface) and degrees."""
    values = parse_floats(text, 6, what)
    if not POSITION_M.all_ok(values[:3]) or not ANGLE_DEG.all_ok(values[3:]):
        raise InputError(f"{what} = '{text}': expected x,y,z as {POSITION_M.expected(3)} and "
                         f"roll,pitch,yaw as {ANGLE_DEG.expected(3)}")
    if values[2] < 0:
        raise InputError(f"{what} = '{text}': z = {values[2]:g} is above the surface: "
                         "expected z >= 0 (z points down; the model has no free surface)")
    return values


def emit_json(data: object) -> None:
    """Print an object as indented standard JSON on stdout (non-finite numbers as null)."""
    print(dumps(data, indent=2))


def add_vehicle_override(parser: argparse.ArgumentParser) -> None:
    """--vehicle NAME|FILE: fly another vehicle than the mission file's."""
    parser.add_argument("--vehicle", type=vehicle_ref, metavar="NAME|FILE",
                        help="fly this vehicle instead of the mission file's (e.g. one written "
                        "by `geoauv identify vehicle`); the mission's failed thrusters apply")
