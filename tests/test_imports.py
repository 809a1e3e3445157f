"""The packages' imports form no circle: module by module, and subpackage by subpackage.

The graph is read from the source (every `import` and `from ... import`, relative ones resolved, those
under `if TYPE_CHECKING:` left out: they never run), so a lazy import inside a function counts too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from conftest import ROOT

PACKAGES = {"clutch_fmu": ROOT / "src" / "clutch_fmu", "cosim": ROOT / "cosim"}


def _modules() -> dict[str, Path]:
    modules = {}
    for name, root in PACKAGES.items():
        for path in sorted(root.rglob("*.py")):
            parts = [name, *path.relative_to(root).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join(parts)] = path
    return modules


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skipped = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skipped |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return skipped


def import_graph() -> dict[str, set[str]]:
    """Module -> the project's modules it imports."""
    modules = _modules()
    graph: dict[str, set[str]] = {}
    for module, path in modules.items():
        tree = ast.parse(path.read_text(), str(path))
        skipped = _type_checking_nodes(tree)
        package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
        targets: set[str] = set()
        for node in ast.walk(tree):
            if id(node) in skipped:
                continue
            if isinstance(node, ast.Import):
                targets |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    prefix = package[: len(package) - node.level + 1]
                    base = ".".join(prefix + ([node.module] if node.module else []))
                targets |= {f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                            for a in node.names}
        graph[module] = {t for t in targets if t in modules and t != module}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One circle of the graph as [a, b, ..., a], or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def _subpackage(module: str) -> str:
    return ".".join(module.split(".")[:2])


def test_the_finder_sees_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_the_graph_is_read():
    graph = import_graph()
    assert "clutch_fmu.plant.parameters" in graph["clutch_fmu.studies.experiment"]
    assert "cosim.master.plan" in graph["cosim.master.algorithm"]


def test_no_module_import_cycle():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import circle: " + " -> ".join(cycle)


@pytest.mark.parametrize("package", sorted(PACKAGES))
def test_no_subpackage_import_cycle(package):
    """clutch_fmu.plant, .control, ... and cosim.ssp, .master, .conformance depend one way only."""
    graph: dict[str, set[str]] = {}
    for module, targets in import_graph().items():
        if module.startswith(package + "."):
            graph.setdefault(_subpackage(module), set()).update(
                _subpackage(t) for t in targets if t.startswith(package + ".") and
                _subpackage(t) != _subpackage(module))
    cycle = find_cycle(graph)
    assert cycle is None, "subpackage circle: " + " -> ".join(cycle)


def test_the_domain_knows_no_fmi():
    """The plant's physics and the control laws are plain Python: no FMI, no master, no studies."""
    for module, targets in import_graph().items():
        if module.startswith(("clutch_fmu.plant", "clutch_fmu.control")):
            bad = sorted(t for t in targets if t.startswith(
                ("cosim", "clutch_fmu.python_fmus", "clutch_fmu.c_fmus", "clutch_fmu.studies",
                 "clutch_fmu.fmi_export", "clutch_fmu.build", "clutch_fmu.cli")))
            assert not bad, f"{module} imports {', '.join(bad)}"


def test_cosim_knows_no_clutch():
    for module, targets in import_graph().items():
        if module.startswith("cosim"):
            assert not [t for t in targets if t.startswith("clutch_fmu")], module
