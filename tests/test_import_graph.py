"""The layers of engine/ and app/: no import cycle between packages, the engine never imports the service, and
plotly stays in the packages that draw.

Every import counts, those inside functions and under TYPE_CHECKING too: a lazy import is still a dependency.
A module's node is its package below engine/ or app/ (`engine.sim` for engine/sim/human/body.py), or the
top-level module itself (`engine.cli`, `app.main`)."""

from __future__ import annotations

import ast
from collections import defaultdict
from functools import cache
from itertools import pairwise
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
TOP_PACKAGES = ("engine", "app")
PLOTLY_NODES = {"engine.pages", "engine.region"}
"""engine.pages draws the pages; engine.region's figure.py builds the region figure that pages and the service
draw."""


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@cache
def _modules() -> dict[str, Path]:
    return {
        _module_name(path): path
        for top in TOP_PACKAGES
        for path in sorted((ROOT / top).rglob("*.py"))
        if "__pycache__" not in path.parts
    }


@cache
def _imports(name: str) -> frozenset[str]:
    """The modules (or packages) that a module imports, with relative imports resolved."""
    path = _modules()[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            # `from engine import cli` imports the module engine.cli, not only the package engine
            found |= {f"{base}.{a.name}" if f"{base}.{a.name}" in _modules() else base for a in node.names}
    return frozenset(found)


def _node(module: str) -> str:
    return ".".join(module.split(".")[:2])


@cache
def _edges() -> dict[tuple[str, str], list[str]]:
    """(importing node, imported node) -> the importing module and what it imports, for nodes of engine/ and
    app/ that differ."""
    edges = defaultdict(list)
    for name in _modules():
        for imported in sorted(_imports(name)):
            if imported.split(".")[0] in TOP_PACKAGES and _node(name) != _node(imported):
                edges[_node(name), _node(imported)].append(f"{name} imports {imported}")
    return dict(edges)


def _strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's components of more than one node."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components = []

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
                components.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return components


def _shortest_cycle(graph: dict[str, set[str]], component: list[str]) -> list[str]:
    """A shortest cycle within a component, as its nodes in order (the first repeated last)."""
    inside = set(component)

    def through(start: str) -> list[str]:
        paths, frontier = {start: [start]}, [start]
        while frontier:
            following = []
            for v in frontier:
                for w in sorted(graph[v] & inside):
                    if w == start:
                        return [*paths[v], start]
                    if w not in paths:
                        paths[w] = [*paths[v], w]
                        following.append(w)
            frontier = following
        raise AssertionError(f"{component} is not strongly connected")

    return min((through(start) for start in component), key=len)


def test_the_module_list_covers_both_packages():
    nodes = {_node(name) for name in _modules()}
    assert {"engine.cli", "engine.commands", "engine.sim", "app.main", "app.cli"} <= nodes


def test_no_import_cycle_between_packages():
    graph: dict[str, set[str]] = defaultdict(set)
    for source, target in _edges():
        graph[source].add(target)
    problems = []
    for component in _strongly_connected(graph):
        cycle = _shortest_cycle(graph, component)
        lines = [f"cycle {' -> '.join(cycle)} (among {', '.join(component)}):"]
        for source, target in pairwise(cycle):
            lines += [f"  {source} -> {target}:", *(f"    {why}" for why in _edges()[source, target])]
        problems.append("\n".join(lines))
    if problems:
        pytest.fail("\n".join(problems), pytrace=False)


def test_the_engine_never_imports_the_service():
    found = [
        why
        for (source, target), whys in _edges().items()
        if (source.split(".")[0], target.split(".")[0]) == ("engine", "app")
        for why in whys
    ]
    if found:
        pytest.fail("\n".join(found), pytrace=False)


def test_only_the_drawing_packages_import_plotly():
    importers = {
        _node(name): f"{name} imports {imported}"
        for name in _modules()
        if name.startswith("engine")
        for imported in _imports(name)
        if imported.split(".")[0] == "plotly"
    }
    assert "engine.pages" in importers
    assert set(importers) <= PLOTLY_NODES, {node: why for node, why in importers.items() if node not in PLOTLY_NODES}
