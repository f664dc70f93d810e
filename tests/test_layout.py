"""The layers of the package: the core imports no edge, and no module import cycle exists.

Layers, lowest first: ``core`` (pure numpy/numba), ``io`` (files in and out), ``machine`` (the
machine file), ``nc`` (G-code), ``report`` (pictures), ``api`` (the Python API), ``cli``. A module
may import ``laserpose.errors``, ``laserpose.version`` and modules of its own layer or a lower one;
the package root, which re-exports the API, is above them all (no module imports it). Imports under
``if TYPE_CHECKING:`` (annotations only) are not counted. The walk reads the sources (AST), so
imports inside functions count too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx

SRC = Path(__file__).resolve().parents[1] / "src"
LAYERS = ("core", "io", "machine", "nc", "report", "api", "cli")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or \
        (isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST, module: str, is_pkg: bool) -> set[str]:
    """Every ``laserpose`` module this module imports (absolute names)."""
    found: set[str] = set()

    def visit(node):
        if isinstance(node, ast.If) and _is_type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == "laserpose")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_pkg else module.split(".")[:-1]
                base = base[:len(base) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if name.split(".")[0] == "laserpose":
                found.add(name)
                found.update(f"{name}.{a.name}" for a in node.names)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


def _graph() -> nx.DiGraph:
    files = sorted((SRC / "laserpose").rglob("*.py"))
    modules = {_module_name(f): f for f in files}
    g = nx.DiGraph()
    for name, f in modules.items():
        g.add_node(name)
        for imp in _imports(ast.parse(f.read_text("utf-8")), name, f.name == "__init__.py"):
            # "from laserpose.x import y": y is a module or a name in x; keep what is a module
            while imp not in modules and "." in imp:
                imp = imp.rsplit(".", 1)[0]
            if imp in modules and imp != name:
                g.add_edge(name, imp)
    return g


def _layer(module: str) -> int:
    parts = module.split(".")
    if len(parts) < 2 or parts[1] == "__main__":
        return len(LAYERS)     # the package root (the API's names) and ``python -m laserpose``
    if parts[1] in ("errors", "version"):
        return -1
    return LAYERS.index(parts[1])


def test_every_module_is_in_a_layer():
    for m in _graph().nodes:
        parts = m.split(".")
        assert len(parts) == 1 or parts[1] in LAYERS + ("errors", "version", "__main__"), m


def test_no_module_imports_a_higher_layer():
    bad = [(a, b) for a, b in _graph().edges if _layer(b) > _layer(a)]
    assert bad == []


def test_core_imports_only_core_and_errors():
    g = _graph()
    core = [m for m in g.nodes if m.startswith("laserpose.core")]
    assert len(core) >= 6
    bad = [(m, d) for m in core for d in g.successors(m)
           if not (d.startswith("laserpose.core") or d in ("laserpose.errors", "laserpose.version"))]
    assert bad == []


def test_no_import_cycles():
    g = _graph()
    # a package's __init__ re-exporting its modules is not a cycle of the design
    cycles = [c for c in nx.simple_cycles(g)]
    assert cycles == []


def test_the_walk_sees_imports_inside_functions_and_skips_type_checking():
    src = ("from typing import TYPE_CHECKING\n"
           "if TYPE_CHECKING:\n    from laserpose.cli import main\n"
           "def f():\n    from laserpose.report.html import write_report\n")
    found = _imports(ast.parse(src), "laserpose.core.x", False)
    assert "laserpose.report.html" in found and not any(n.startswith("laserpose.cli") for n in found)
