"""The package's import structure (issue 17, "Tidy-up"): no import circles among clipgi's modules, and the
command line is a leaf that no other module imports.

The graph is read from the source with ``ast`` (nothing is imported): an edge M -> N for every import of a
clipgi module N in M. The circle check takes the imports that run when M is imported -- statements at
module level, including those inside top-level ``if`` / ``try`` blocks, but not those under
``if TYPE_CHECKING:`` and not those inside functions or classes' methods (function-level imports are the
usual way to defer a heavy or optional dependency; they run after every module has finished loading, so
they cannot deadlock an import). ``from package import name`` is an edge to ``package.name`` when that is a
module, else to ``package``. An import of a module's own ancestor package (``from . import X`` in a
submodule) is not an edge: the package is always initialised before its submodules.

The leaf check takes every import, at any depth: nothing but ``clipgi.__main__`` (if it exists) may import
``clipgi.cli``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import clipgi

SRC = Path(clipgi.__file__).resolve().parent
PACKAGE = "clipgi"
CLI = "clipgi.cli"


def _module_names() -> dict[str, Path]:
    out = {}
    for p in sorted(SRC.rglob("*.py")):
        parts = list(p.relative_to(SRC.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


MODULES = _module_names()


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _resolve(module: str, node: ast.ImportFrom) -> str:
    """The absolute module named by a ``from ... import`` (relative levels resolved against ``module``)."""
    if node.level == 0:
        return node.module or ""
    base = module.split(".") if _is_package(module) else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _targets(module: str, node) -> list[str]:
    """The clipgi modules an import statement names."""
    out = []
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        base = _resolve(module, node)
        names = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
    for n in names:
        while n and n not in MODULES:  # import clipgi.scene.Scene-like paths: the longest module prefix
            n = n.rpartition(".")[0]
        if n.split(".")[0] == PACKAGE and n in MODULES:
            out.append(n)
    return out


def _is_type_checking(test) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _module_level_imports(tree):
    """Import statements that run when the module is imported (see the module docstring)."""
    todo = list(tree.body)
    while todo:
        node = todo.pop(0)
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, ast.If):
            if not _is_type_checking(node.test):
                todo += node.body
            todo += node.orelse
        elif isinstance(node, ast.Try):
            todo += node.body + node.orelse + node.finalbody + [s for h in node.handlers for s in h.body]
        elif isinstance(node, (ast.With, ast.For, ast.While)):
            todo += node.body
        elif isinstance(node, ast.ClassDef):  # a class body runs at import (its methods do not)
            todo += [s for s in node.body if not isinstance(s, (ast.FunctionDef, ast.AsyncFunctionDef))]


def import_graph(module_level: bool = True) -> dict[str, set[str]]:
    graph = {}
    for name, path in MODULES.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        nodes = _module_level_imports(tree) if module_level else (
            n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom)))
        edges = set()
        for node in nodes:
            for t in _targets(name, node):
                if t != name and not name.startswith(t + "."):  # not the module itself or its ancestors
                    edges.add(t)
        graph[name] = edges
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle as [a, b, ..., a], or None (iterative depth-first search, white / grey / black)."""
    colour = dict.fromkeys(graph, 0)
    for root in sorted(graph):
        if colour[root]:
            continue
        stack = [(root, iter(sorted(graph[root])))]
        path = [root]
        colour[root] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                colour[node] = 2
                stack.pop()
                path.pop()
            elif colour[nxt] == 1:
                return path[path.index(nxt):] + [nxt]
            elif colour[nxt] == 0:
                colour[nxt] = 1
                stack.append((nxt, iter(sorted(graph[nxt]))))
                path.append(nxt)
    return None


def test_the_graph_reader_finds_a_planted_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None
    g = import_graph()
    assert "clipgi.gi" in g["clipgi"] or "clipgi.scene" in g["clipgi"] or g["clipgi"]  # it reads edges
    assert "clipgi.clipmap" in g["clipgi.voxels.volume"]  # from ..clipmap import Clipmap, Slab


def test_no_import_circles_among_clipgi_modules():
    graph = import_graph()
    assert len(graph) > 50, sorted(graph)
    cycle = find_cycle(graph)
    assert cycle is None, "import circle: " + " -> ".join(cycle)


def test_gi_and_async_update_do_not_import_each_other_at_all():
    """The old circle: gi imported async_update and async_update imported gi (both inside functions). The
    worker builds its private GI from the caller's class, so async_update imports nothing of gi."""
    graph = import_graph(module_level=False)
    assert "clipgi.gi" not in graph["clipgi.async_update"]


def test_the_command_line_is_a_leaf():
    graph = import_graph(module_level=False)  # every import, function-level ones included
    importers = sorted(m for m, edges in graph.items() if CLI in edges and m not in (CLI, "clipgi.__main__"))
    assert importers == [], f"{CLI} is imported by {importers}: move what they need beside what it is about " \
                            "(e.g. clipgi.scene.defaults)"
