"""Progress on stderr for the commands that work longer than a moment (tqdm).

Shown only on a terminal, and never with ``geoauv --quiet`` (which sets GEOAUV_QUIET=1 for
the process and its workers), so that piped or logged output stays clean. Lines a command
prints while a bar is drawn go through :func:`write`, which lifts the bar, writes the line
and draws the bar again below it.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import TextIO

STAGE_LAYOUT = "{l_bar}{bar}| stage {n_fmt}/{total_fmt} [{elapsed}{postfix}]"  # no rates
_drawn: list = []  # the bars on the terminal now (innermost last)


def enabled() -> bool:
    """Progress is drawn: stderr is a terminal and --quiet was not given."""
    return not os.environ.get("GEOAUV_QUIET") and sys.stderr.isatty()


@contextmanager
def bar(total: int | None, desc: str, unit: str = "step", show: bool = True,
        layout: str | None = None) -> Iterator:
    """A tqdm bar of ``total`` steps (None: a count without an end) on stderr, disabled where
    progress is not shown (or not ``show``); removed from the terminal when the block ends.
    ``layout``: tqdm's ``bar_format``."""
    from tqdm import tqdm

    with tqdm(total=total, desc=desc, unit=unit, disable=not (show and enabled()),
              file=sys.stderr,
              leave=False, ncols=_width(), bar_format=layout) as progress:
        if not progress.disable:
            _drawn.append(progress)
        try:
            yield progress
        finally:
            if progress in _drawn:
                _drawn.remove(progress)


def write(text: str, stream: TextIO | None = None) -> None:
    """``text`` and a newline on ``stream`` (stderr by default), flushed, without tearing a
    bar being drawn (tqdm.write: the bar is cleared, the line written, the bar drawn again)."""
    stream = stream or sys.stderr
    if _drawn:
        from tqdm import tqdm

        tqdm.write(text, file=stream)
    else:
        stream.write(text + "\n")
    stream.flush()


def _width() -> int:
    """The terminal's width, 80 where it reports none (a terminal of 0 columns)."""
    try:
        return os.get_terminal_size(sys.stderr.fileno()).columns or 80
    except OSError:
        return 80


@contextmanager
def stages(command: str, names: Sequence[str]) -> Iterator:
    """Steps of a command by name: ``with stages("plan", ("planning", "flying")) as step:
    step("planning"); ...; step("flying"); ...`` shows "plan: flying 1/2" and how long.
    ``step(name, detail)`` also says how far the stage is ("12 of 45 s"); a stage may be
    named again to renew its detail, and stages may be skipped, not gone back to."""
    with bar(len(names), command, unit="stage", layout=STAGE_LAYOUT) as progress:
        done = [0]

        def step(name: str, detail: str | None = None) -> None:
            k = list(names).index(name)
            progress.update(k - done[0])
            done[0] = k
            progress.set_description(f"{command}: {name}", refresh=False)
            progress.set_postfix_str(detail or "")

        yield step
        progress.update(len(names) - done[0])
