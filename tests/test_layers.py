"""The import contract of the package (docs/architecture.md, "Layers"): each layer imports
only what lies below it, and no two files import each other in a circle. Imports are read
from the source (every ``import geoauv...`` and ``from geoauv... import``, inside functions
too), not run."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "geoauv"
# What may never import what: (importer, imported prefixes, except these, why).
NEVER = (
    ("geoauv.core", ("geoauv.",), ("geoauv.core",), "the kernels import only each other"),
    ("geoauv.se3", ("geoauv.",), ("geoauv.core",), "SE(3) stands on the kernels alone"),
    ("geoauv.sensing", ("geoauv.control", "geoauv.station", "geoauv.commands", "geoauv.cli",
                        "geoauv.runner", "geoauv.robust", "geoauv.identify"), (),
     "sensing lies below control and station"),
    ("geoauv.control", ("geoauv.station", "geoauv.commands", "geoauv.cli", "geoauv.runner",
                        "geoauv.robust", "geoauv.identify"), (),
     "control flies plans; the station, the CLI and the studies use it"),
    ("geoauv.simulate", ("geoauv.control", "geoauv.station", "geoauv.commands"), (),
     "the integrator knows no controller"),
)


def module_name(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path) -> set[str]:
    """The geoauv modules the file imports when it runs (``from geoauv.a import b`` names
    geoauv.a.b when that is a module, else geoauv.a); imports for type checkers alone
    (under ``if TYPE_CHECKING:``) do not run and are not counted."""
    found = set()
    for node in _running(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("geoauv")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0 \
                and node.module.startswith("geoauv"):
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                found.add(sub if _exists(sub) else node.module)
    return found


def _running(tree: ast.AST):
    """The nodes of the tree outside ``if TYPE_CHECKING:`` blocks."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) \
                and node.test.id == "TYPE_CHECKING":
            yield from (n for child in node.orelse for n in _running_with(child))
            continue
        yield node
        yield from _running(node)


def _running_with(node: ast.AST):
    yield node
    yield from _running(node)


def _exists(module: str) -> bool:
    base = SRC.joinpath(*module.split("."))
    return base.with_suffix(".py").exists() or (base / "__init__.py").exists()


GRAPH = {module_name(p): imports(p) for p in PACKAGE.rglob("*.py")}


@pytest.mark.parametrize("importer, forbidden, allowed, why", NEVER)
def test_no_import_runs_back_up(importer, forbidden, allowed, why):
    broken = sorted(f"{m} -> {i}" for m, found in GRAPH.items()
                    if m == importer or m.startswith(importer + ".")
                    for i in found if i.startswith(forbidden) and not i.startswith(allowed)
                    and i != "geoauv")
    assert not broken, f"{why}: {broken}"


def test_no_file_circles():
    """No module reaches itself through the imports of others (depth-first search)."""
    state: dict[str, int] = {}  # 1: on the path, 2: done
    circles = []

    def visit(module: str, path: list[str]) -> None:
        state[module] = 1
        for nxt in sorted(GRAPH.get(module, ())):
            if nxt == module or nxt not in GRAPH or nxt == "geoauv":
                continue
            if state.get(nxt) == 1:
                circles.append(path[path.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, path + [nxt])
        state[module] = 2

    for module in sorted(GRAPH):
        if module not in state:
            visit(module, [module])
    assert not circles, " ; ".join(" -> ".join(c) for c in circles)


def test_the_contract_sees_the_imports():
    """The reader finds the imports it judges: the flight loop's of the kernels, the
    station's of sensing."""
    assert "geoauv.core.loop" in GRAPH["geoauv.control.flight"]
    assert "geoauv.sensing.models" in GRAPH["geoauv.station.virtual"]
    assert "geoauv.core.lie" in GRAPH["geoauv.se3"]
    assert "geoauv.robust.target" not in GRAPH["geoauv.robust.target_report"]  # type-only
    assert "geoauv.robust.target_report" in GRAPH["geoauv.robust.target"]  # inside a function


def test_no_function_takes_more_than_eight_parameters():
    """Issue 25, point 3: no function of the package takes more than 8 parameters (``self``
    and ``cls`` not counted; keyword-only and ``*args``/``**kwargs`` counted). Read from the
    AST of every module, so a new one is found the day it is written."""
    root = Path(__file__).resolve().parents[1] / "src" / "geoauv"
    crowded = []
    for path in root.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                args = node.args
                names = [a.arg for a in (*args.posonlyargs, *args.args, *args.kwonlyargs)]
                count = len(names) + bool(args.vararg) + bool(args.kwarg)
                count -= bool(names) and names[0] in ("self", "cls")
                if count > 8:
                    crowded.append(f"{path.relative_to(root)}:{node.lineno} {node.name} {count}")
    assert not crowded, crowded
