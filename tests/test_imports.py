"""The cell model sits at the bottom of the package: no import cycle passes through the cell, its loader, its
files, the collision scene, the allowed pairs or the kinematics.

The graph is read from the source with ``ast``: every import statement of a module, at module level or inside a
function (imports under ``if TYPE_CHECKING:`` never run and are left out), relative imports resolved. Importing
``a.b.c`` runs the ``__init__`` of ``a.b`` first, so it is an edge to ``a.b`` as well, unless the importer is
itself inside ``a.b`` (whose ``__init__`` is then already running or done); ``from a.b import c`` is an edge to
``a.b`` and, when ``c`` is a submodule, to ``a.b.c``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import fiberpost

PACKAGE = Path(fiberpost.__file__).resolve().parent
BOTTOM = ("fiberpost.cell", "fiberpost.cellload", "fiberpost.cellfile", "fiberpost.collision", "fiberpost.allowed")
"""With every ``fiberpost.kinematics`` module: the modules no import cycle may pass through."""


def _modules() -> dict[str, Path]:
    """Every module of the package by its dotted name (a package by its own name, for its ``__init__``)."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = ("fiberpost",) + path.relative_to(PACKAGE).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING"
            or isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _import_nodes(node: ast.AST):
    """The import statements under ``node`` that run (all but those under ``if TYPE_CHECKING:``)."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, (ast.Import, ast.ImportFrom)):
            yield child
        elif isinstance(child, ast.If) and _is_type_checking(child.test):
            yield from _import_nodes(ast.Module(body=child.orelse, type_ignores=[]))
        else:
            yield from _import_nodes(child)


def _with_packages(target: str, importer: str, modules: dict[str, Path]) -> set[str]:
    """``target`` and the packages above it whose ``__init__`` importing it runs: all but the importer itself
    and the packages above the importer (whose ``__init__`` is running or done when the importer runs)."""
    parts = target.split(".")
    above = {".".join(importer.split(".")[:n]) for n in range(1, importer.count(".") + 1)}
    if modules[importer].name == "__init__.py":
        above.add(importer)
    return {m for m in (".".join(parts[:n]) for n in range(1, len(parts) + 1))
            if m in modules and m != importer and m not in above}


def import_graph() -> dict[str, set[str]]:
    """Module -> the package's modules it imports."""
    modules = _modules()
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in _import_nodes(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                base = package.split(".")[:package.count(".") + 2 - node.level] if node.level else []
                source = ".".join(base + ([node.module] if node.module else []))
                targets = [source] + [f"{source}.{alias.name}" for alias in node.names]
            for target in targets:
                graph[name] |= _with_packages(target, name, modules)
    return graph


def shortest_cycle(graph: dict[str, set[str]], start: str) -> list[str] | None:
    """A shortest cycle of imports from ``start`` back to it, as the modules along it; None if there is none."""
    before: dict[str, str] = {}
    frontier = [start]
    while frontier:
        following = []
        for module in frontier:
            for target in sorted(graph[module]):
                if target == start:
                    path = [module]
                    while path[-1] != start:
                        path.append(before[path[-1]])
                    return [start, *reversed(path[:-1]), start]
                if target not in before:
                    before[target] = module
                    following.append(target)
        frontier = following
    return None


def _bottom(graph: dict[str, set[str]]) -> list[str]:
    return sorted(m for m in graph if m in BOTTOM or m == "fiberpost.kinematics"
                  or m.startswith("fiberpost.kinematics."))


def test_no_import_cycle_passes_through_the_cell_model_its_files_collision_or_kinematics():
    graph = import_graph()
    cycles = [c for c in (shortest_cycle(graph, m) for m in _bottom(graph)) if c]
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_the_graph_holds_the_imports_of_the_source():
    """Module-level, in-function and package imports are all edges, so the test above cannot pass on an empty
    graph."""
    graph = import_graph()
    assert set(BOTTOM) <= set(graph) and len(_bottom(graph)) >= 10
    assert "fiberpost.cell" in graph["fiberpost.collision"]                 # from .cell import Cell
    assert {"fiberpost.kinematics.links", "fiberpost.kinematics"} <= graph["fiberpost.collision"]   # .kinematics.links
    assert "fiberpost.kinematics.urdf" in graph["fiberpost.kinematics"]     # inside a function
    assert {"fiberpost.kinematics.opw", "fiberpost.cache"} <= graph["fiberpost.kinematics"]        # from . import opw
    assert "fiberpost.kinematics" not in graph["fiberpost.kinematics.chain"]   # its own package: already running


def test_a_cycle_is_found_and_named():
    graph = {"a": {"b"}, "b": {"c", "d"}, "c": {"a"}, "d": set()}
    assert shortest_cycle(graph, "a") == ["a", "b", "c", "a"]
    assert shortest_cycle(graph, "d") is None
    assert shortest_cycle({"a": {"a"}}, "a") == ["a", "a"]
