"""The package seams: no import circle among service modules, and ``control`` reaches ``learning`` only in
its registry (the composition root's loader)."""

import ast
from pathlib import Path

SERVICE = Path(__file__).resolve().parents[1] / "service"


def _imports() -> dict[str, set[str]]:
    """Every ``service.*`` module a module imports at run time (function-level imports included)."""
    out = {}
    for f in SERVICE.rglob("*.py"):
        name = ".".join(f.relative_to(SERVICE.parent).with_suffix("").parts).removesuffix(".__init__")
        tree = ast.parse(f.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
                node.body = []  # type-only imports are not run
        deps = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("service"):
                deps.add(node.module)
            elif isinstance(node, ast.Import):
                deps |= {a.name for a in node.names if a.name.startswith("service")}
        out[name] = deps
    return out


def test_no_import_circle():
    graph = _imports()
    state, cycles = {}, []

    def visit(m, path):
        state[m] = 1
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                cycles.append(path[path.index(d):] + [d])
            elif d in graph and not state.get(d):
                visit(d, path + [d])
        state[m] = 2

    for m in sorted(graph):
        if not state.get(m):
            visit(m, [m])
    assert cycles == []


def test_control_imports_learning_only_in_the_registry():
    graph = _imports()
    users = {m for m, deps in graph.items() if m.startswith("service.control")
             and any(d.startswith("service.learning") for d in deps)}
    assert users <= {"service.control.registry"}
