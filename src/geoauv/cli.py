"""The ``geoauv`` command: wires the sub-commands of :mod:`geoauv.commands` together.

Every user mistake ends in one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from geoauv.commands.args import Parser
from geoauv.errors import GeoauvError, escaped


def build_parser() -> argparse.ArgumentParser:
    """The full command tree; each sub-command module adds its own parsers."""
    from geoauv.commands import (
        connection_cmd,
        dvf_cmd,
        identify_cmd,
        mission_cmd,
        plan_cmd,
        robust_cmd,
        simulate_cmd,
        station_cmd,
        vehicle_cmd,
    )

    parser = Parser(
        prog="geoauv",
        description="Geometric motion planning and simulation for under-actuated underwater "
        "vehicles (Andonian, Geometric Path Planning for a Lego AUV).",
    )
    from geoauv import __version__

    parser.add_argument("--version", action="version", version=f"geoauv {__version__}")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bars on stderr (they show only on a terminal)")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser,
                                metavar="COMMAND")
    for module in (vehicle_cmd, simulate_cmd, connection_cmd, dvf_cmd, mission_cmd, plan_cmd,
                   identify_cmd, station_cmd, robust_cmd):
        module.register(sub)
    return parser


# Library fields whose option has another name (the field carries its unit, or its object).
FIELD_OPTIONS = {"rate_hz": "--rate", "latency_s": "--latency", "jitter_s": "--jitter",
                 "margin": "--thrust-margin", "dask.address": "--dask", "dask.ca": "--dask-ca",
                 "dask.cert": "--dask-cert", "dask.key": "--dask-key",
                 "dask.insecure": "--dask-insecure", "dask.connect_s": "--dask-timeout",
                 "dask.workers_s": "--dask-wait-workers"}


def options_by_dest(parser: argparse.ArgumentParser) -> dict[str, str]:
    """Each option's ``dest`` -> its long form, over every sub-command (``link`` ->
    ``--link``), and FIELD_OPTIONS: how a library error's field is shown as the option it
    came from."""
    found: dict[str, str] = dict(FIELD_OPTIONS)
    stack = [parser]
    while stack:
        for action in stack.pop()._actions:
            if isinstance(action, argparse._SubParsersAction):
                stack.extend(action.choices.values())
            elif action.option_strings:
                found.setdefault(action.dest, max(action.option_strings, key=len))
    return found


def command_paths(parser: argparse.ArgumentParser) -> list[list[str]]:
    """The words of every command and sub-command, the shorter first: ``[]`` (``geoauv``
    itself), ``["mission"]``, ..., ``["mission", "run"]``, ... (the start-up benchmark and
    test run ``--help`` of each)."""
    paths, queue = [], [([], parser)]
    while queue:
        words, node = queue.pop(0)
        paths.append(words)
        for action in node._actions:
            if isinstance(action, argparse._SubParsersAction):
                queue.extend(([*words, name], child) for name, child in action.choices.items())
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``geoauv`` and ``python -m geoauv``."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or a usage error already written as one line
        return int(exc.code or 0)
    if args.quiet:
        os.environ["GEOAUV_QUIET"] = "1"  # read by geoauv.progress, inherited by workers
    try:
        return int(args.run(args) or 0)
    except GeoauvError as exc:
        line = exc.shown(options_by_dest(parser))
        sys.stderr.write(f"geoauv: error: {escaped(line)}\n")
        return 2
    except KeyboardInterrupt:  # Ctrl-C: output folders are staged, so nothing is half-written
        sys.stderr.write("geoauv: interrupted (Ctrl-C): staged output discarded\n")
        return 130
    except BrokenPipeError:  # output piped into head and the like
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115
        return 0
