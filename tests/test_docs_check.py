"""tools/docs_check.py runs a command shown in several files once, only where no command of
a file reads what it writes or writes what it reads (otherwise each file runs its own)."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

import docs_check  # noqa: E402
from docs_check import Block, repeated, standalone  # noqa: E402


def _files(**texts: str) -> dict[str, list[Block]]:
    return {name: [Block(name, 1, "sh", body)] for name, body in texts.items()}


def test_a_command_shown_twice_runs_once_in_the_first_file():
    same = repeated(_files(**{"README.md": "geoauv mission list\ngeoauv plan --to 1 --out runs/a\n",
                              "docs/b.md": "geoauv   mission list\n"}))
    assert same == {("docs/b.md", "geoauv   mission list"): "README.md:1"}


def test_a_command_whose_output_its_file_reads_later_runs_in_that_file():
    plan = "geoauv plan --to 1 --out runs/a"
    same = repeated(_files(**{"README.md": plan + "\n",
                              "docs/b.md": plan + "\ngeoauv log export runs/a/x.mcap\n"}))
    assert same == {}
    assert not standalone(plan, ["geoauv log export runs/a/x.mcap"])
    assert standalone(plan, ["geoauv log export runs/b/x.mcap"])


def test_a_command_reading_what_an_earlier_one_made_is_never_shared():
    fly = "geoauv mission run mission1 --vehicle runs/v.toml --out runs/m"
    assert not standalone(fly, ["geoauv identify vehicle p.toml --out runs/v.toml"])


def test_background_network_and_compound_commands_are_never_shared():
    for command in ("geoauv vehicle-sim --listen 127.0.0.1:5760 &",
                    "geoauv mission fly m.toml --link tcp://127.0.0.1:5760 --out runs/f",
                    "cd runs && ls", "make test"):
        assert not standalone(command, [])
    assert docs_check.ROOT.joinpath("examples").is_dir()  # project paths count as inputs
    assert standalone("geoauv identify decay examples/identify/lauv-decay.toml", [])


def test_files_that_talk_over_the_network_start_first_each_group_in_order():
    files = _files(**{"README.md": "geoauv mission fly m.toml --link tcp://127.0.0.1:5760\n",
                      "docs/a.md": "geoauv mission list\n",
                      "docs/b.md": "geoauv vehicle-sim --listen 127.0.0.1:5760 &\n",
                      "docs/c.md": "geoauv vehicle list\n"})
    files["docs/d.md"] = [Block("docs/d.md", 1, "python",
                                "import geoauv  # talks to tcp://127.0.0.1:5760\n")]
    order = [blocks[0].file for blocks in docs_check.by_network(files)]
    assert order == ["README.md", "docs/b.md", "docs/d.md", "docs/a.md", "docs/c.md"]
