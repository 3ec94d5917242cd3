"""Progress on stderr: drawn on a terminal, never when stderr is not one or with --quiet."""

import io
import sys

from geoauv import progress


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _draw(monkeypatch, stream, quiet: bool) -> str:
    monkeypatch.setattr(sys, "stderr", stream)
    if quiet:
        monkeypatch.setenv("GEOAUV_QUIET", "1")
    else:
        monkeypatch.delenv("GEOAUV_QUIET", raising=False)
    with progress.stages("plan", ("planning", "flying")) as step:
        step("planning")
        step("flying")
    return stream.getvalue()


def test_stages_are_drawn_on_a_terminal(monkeypatch):
    text = _draw(monkeypatch, Terminal(), quiet=False)
    assert "plan: flying" in text and "1/2" in text


def test_quiet_and_pipes_draw_nothing(monkeypatch):
    assert _draw(monkeypatch, Terminal(), quiet=True) == ""
    assert _draw(monkeypatch, io.StringIO(), quiet=False) == ""


def test_cli_quiet_sets_the_switch(monkeypatch, capsys):
    from geoauv.cli import main

    monkeypatch.delenv("GEOAUV_QUIET", raising=False)
    assert main(["--quiet", "vehicle", "list", "--json"]) == 0
    import os

    assert os.environ.get("GEOAUV_QUIET") == "1"
    monkeypatch.delenv("GEOAUV_QUIET", raising=False)
    assert '"vehicles"' in capsys.readouterr().out


def test_a_line_written_under_a_bar_is_not_torn(monkeypatch):
    """``progress.write`` lifts the bar, writes the line, draws the bar again; without a bar
    (or piped) it is the line alone."""
    screen = Terminal()
    monkeypatch.setattr(sys, "stderr", screen)
    monkeypatch.delenv("GEOAUV_QUIET", raising=False)
    with progress.stages("mission fly", ("connecting", "flying")) as step:
        step("flying", "3 of 10 s")
        before = screen.getvalue()
        progress.write("12:00:00 station: link up")
        after = screen.getvalue()[len(before):]
    assert "mission fly: flying" in before and "3 of 10 s" in before
    line = after.index("12:00:00 station: link up\n")
    assert "\r" in after[:line]  # the bar was cleared first (carriage return, blanks)
    assert "mission fly: flying" in after[line:]  # and drawn again below the line
    piped = io.StringIO()
    monkeypatch.setattr(sys, "stderr", piped)
    progress.write("a line")
    assert piped.getvalue() == "a line\n"
