"""One line per thing that happened, on stderr, for the station programs (no logging setup to
get wrong, captured by the tests as any stderr output)."""

from __future__ import annotations

import sys
import time

from geoauv.errors import escaped
from geoauv.progress import write


def say(source: str, text: str) -> None:
    """``HH:MM:SS source: text`` on stderr, flushed; control characters from the data it
    quotes (page fields, names) escaped, so each is one line that cannot act on the terminal
    (and, under a progress bar, a line above it: ``progress.write``)."""
    write(f"{time.strftime('%H:%M:%S')} {source}: {escaped(text)}", sys.stderr)
