"""The benchmark scripts explain themselves: each parses its command line with argparse (so
``--help`` prints what it measures and a wrong argument is one line), none reads
``sys.argv`` by hand. Read from the scripts' syntax trees; nothing is run."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

BENCHMARKS = sorted((Path(__file__).resolve().parents[1] / "benchmarks").glob("*.py"))


def _hand_parsed(tree: ast.AST) -> list[int]:
    """Lines that read ``sys.argv``."""
    return [node.lineno for node in ast.walk(tree)
            if isinstance(node, ast.Attribute) and node.attr == "argv"
            and isinstance(node.value, ast.Name) and node.value.id == "sys"]


def _parses(tree: ast.AST) -> bool:
    """The script builds an ``argparse.ArgumentParser``."""
    return any(isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
               and node.func.attr == "ArgumentParser" for node in ast.walk(tree))


@pytest.mark.parametrize("script", BENCHMARKS, ids=lambda p: p.name)
def test_every_benchmark_parses_its_arguments_with_argparse(script: Path):
    tree = ast.parse(script.read_text(encoding="utf-8"))
    assert _hand_parsed(tree) == [], f"{script.name} reads sys.argv by hand"
    assert _parses(tree), f"{script.name} has no ArgumentParser (no --help)"


def test_the_check_sees_a_script_written_the_old_way():
    old = ast.parse("import sys\nif __name__ == '__main__':\n    main(int(sys.argv[1]))\n")
    assert _hand_parsed(old) == [3] and not _parses(old)
    new = ast.parse("import argparse\nargparse.ArgumentParser(description='x').parse_args()\n")
    assert _hand_parsed(new) == [] and _parses(new)
