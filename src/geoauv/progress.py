"""Progress on stderr for the commands that work longer than a moment (tqdm).

Shown only on a terminal, and never with ``geoauv --quiet`` (which sets GEOAUV_QUIET=1 for
the process and its workers), so that piped or logged output stays clean.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager


def enabled() -> bool:
    """Progress is drawn: stderr is a terminal and --quiet was not given."""
    return not os.environ.get("GEOAUV_QUIET") and sys.stderr.isatty()


def bar(total: int, desc: str, unit: str = "step"):
    """A tqdm bar of ``total`` steps on stderr (disabled where progress is not shown)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, disable=not enabled(), file=sys.stderr,
                leave=False, ncols=_width())


def _width() -> int:
    """The terminal's width, 80 where it reports none (a terminal of 0 columns)."""
    try:
        return os.get_terminal_size(sys.stderr.fileno()).columns or 80
    except OSError:
        return 80


@contextmanager
def stages(command: str, names: Sequence[str]) -> Iterator:
    """Steps of a command by name: ``with stages("plan", ("planning", "flying")) as step:
    step("planning"); ...; step("flying"); ...`` shows "plan: flying 1/2" and how long."""
    with bar(len(names), command, unit="stage") as progress:
        done = [0]

        def step(name: str) -> None:
            k = list(names).index(name)
            progress.update(k - done[0])
            done[0] = k
            progress.set_description(f"{command}: {name}")

        yield step
        progress.update(len(names) - done[0])
