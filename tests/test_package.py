"""The package as a whole: what ``import redopt`` loads, what it exports, and an import graph
without circles."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import redopt

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("pandas", "matplotlib", "redopt.bench", "redopt.plot", "redopt.paper")


def test_import_redopt_stays_light():
    code = f"import redopt, sys; print(sorted(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[]", f"import redopt loaded {out.stdout.strip()}"


def test_heavy_subpackages_load_on_first_use():
    code = "import redopt, sys; redopt.bench.load; redopt.plot.run_figure; print('pandas' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "True"
    with pytest.raises(AttributeError, match="has no attribute 'nothing'"):
        redopt.nothing  # noqa: B018


def test_exports():
    for name in redopt.__all__:
        assert getattr(redopt, name) is not None, name
    from redopt.trajectory import Arc, HandPath, Segment, Trajectory, Waypoints

    assert redopt.HandPath is HandPath and issubclass(redopt.Segment, HandPath)
    assert {Arc, Segment, Trajectory, Waypoints} <= {getattr(redopt, n) for n in redopt.__all__}
    assert redopt.ResolvedRateLaw.__module__ == "redopt.resolved_rate"


# -- import circles ----------------------------------------------------------------------------------


def import_graph(package: Path) -> dict[str, set[str]]:
    """Module -> the modules of the same package it imports, at module level or inside functions
    (``if TYPE_CHECKING:`` blocks aside). Package ``__init__`` files, which re-export, are left
    out as sources and targets: importing ``a.b`` runs ``a/__init__`` first anyway."""
    base = package.parent
    modules: dict[str, tuple[Path, bool]] = {}
    for f in package.rglob("*.py"):
        parts = list(f.relative_to(base).with_suffix("").parts)
        is_init = parts[-1] == "__init__"
        modules[".".join(parts[:-1] if is_init else parts)] = (f, is_init)
    inits = {m for m, (_, is_init) in modules.items() if is_init}
    graph: dict[str, set[str]] = {}
    for name, (f, is_init) in modules.items():
        if is_init:
            continue
        tree = ast.parse(f.read_text())
        skipped = {
            id(n)
            for node in ast.walk(tree)
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
            for n in ast.walk(node)
        }
        targets: set[str] = set()
        for node in ast.walk(tree):
            if id(node) in skipped:
                continue
            if isinstance(node, ast.ImportFrom):
                here = name.split(".")[:-1]
                origin = ".".join(here[: len(here) - node.level + 1] + [node.module or ""]).strip(".")
                if not node.level:
                    origin = node.module or ""
                for alias in node.names:
                    full = f"{origin}.{alias.name}"
                    targets.add(full if full in modules else origin)
            elif isinstance(node, ast.Import):
                targets |= {a.name for a in node.names}
        graph[name] = {t for t in targets if t in modules and t not in inits and t != name}
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_package_has_no_import_circle():
    graph = import_graph(ROOT / "redopt")
    assert "redopt.paper.figures" in graph and "redopt.bench.case" in graph  # the walk saw the subpackages
    assert "redopt.run" in graph["redopt.simulate"]
    assert circles(graph) == []


def test_the_circle_check_finds_a_circle(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("from . import a\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .sub.b import thing\n")
    (pkg / "sub" / "b.py").write_text("def thing():\n    from ..a import x\n")  # inside a function counts
    (pkg / "c.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .a import x\n")
    graph = import_graph(pkg)
    assert graph == {"pkg.a": {"pkg.sub.b"}, "pkg.sub.b": {"pkg.a"}, "pkg.c": set()}
    assert circles(graph) == [["pkg.a", "pkg.sub.b"]]
