"""The packages point one way: ``schemas`` <- ``link`` <- ``client`` <- ``service`` (``service``
may use ``client``, e.g. the simulated robot drives a ``RobotLink``; never the reverse), and no
two modules import each other, directly or around a circle. Read from the sources with ``ast``
(every import: top level, inside functions and under ``TYPE_CHECKING``), not by importing."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("schemas", "link", "client", "service")
"""Lowest first: a package may import the packages before it, not those after it."""


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for layer in LAYERS for p in sorted((ROOT / layer).rglob("*.py"))}


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The project modules ``name`` imports (``from pkg import mod`` resolves to ``pkg.mod``
    where that is a module; relative imports resolved)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            targets = [f"{module}.{alias.name}" if f"{module}.{alias.name}" in known else module
                       for alias in node.names]
        else:
            continue
        for target in targets:
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    known = set(modules)
    return {name: _imports(name, path, known) for name, path in modules.items()}


def test_the_graph_is_read() -> None:
    graph = _graph()
    assert "link.codec" in graph["client.robot_link"]
    assert "schemas.base" in graph["link.codec"]
    assert "service.core.dwa.options" in graph["service.core.dwa"]  # a relative import


def test_no_package_imports_a_package_above_it() -> None:
    rank = {layer: i for i, layer in enumerate(LAYERS)}
    back = sorted(f"{a} -> {b}" for a, targets in _graph().items() for b in targets
                  if rank[b.split(".")[0]] > rank[a.split(".")[0]])
    assert back == []


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of ``graph``, else ``None`` (iterative depth-first search)."""
    state: dict[str, int] = {}  # 1: on the path, 2: done
    for root in sorted(graph):
        if root in state:
            continue
        path, stack = [root], [iter(sorted(graph[root]))]
        state[root] = 1
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            elif nxt not in state:
                state[nxt] = 1
                path.append(nxt)
                stack.append(iter(sorted(graph[nxt])))
    return None


def test_no_import_cycle_between_modules() -> None:
    graph = _graph()
    # a package's __init__ re-exporting its modules is no circle with them
    acyclic = {a: {b for b in targets if not a.startswith(b + ".")}
               for a, targets in graph.items()}
    assert _cycle(acyclic) is None, " -> ".join(_cycle(acyclic) or [])


@pytest.mark.parametrize("graph, circle", [
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}}, True),
    ({"a": {"b", "c"}, "b": {"c"}, "c": set()}, False),
])
def test_the_cycle_finder_finds_cycles(graph, circle) -> None:
    assert (_cycle(graph) is not None) == circle
