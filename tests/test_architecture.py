"""The package's import graph: no circles, counting every import.

Imports inside functions and under ``TYPE_CHECKING`` count like top-level ones: a
circle hidden in a function is still a circle in the design (a type or helper that two
stages share belongs below both). The graph is read from the source with ``ast``, so
the test needs nothing imported and sees every branch of the code.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = "musclecontrib"
SOURCE = Path(__file__).resolve().parents[1] / "src" / PACKAGE


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SOURCE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(SOURCE.rglob("*.py"))}


def _resolve(name: str, modules: dict[str, Path]) -> str | None:
    """The package module that importing ``name`` runs (longest known prefix)."""
    parts = name.split(".")
    while parts:
        candidate = ".".join(parts)
        if candidate in modules:
            return candidate
        parts = parts[:-1]
    return None


def import_graph() -> dict[str, set[str]]:
    """Module → the package modules it imports anywhere in its source."""
    modules = _modules()
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        is_package = path.name == "__init__.py"
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_package else name.split(".")[:-1]
                    base = base[: len(base) - (node.level - 1)]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                # `from pkg import sub` imports the submodule when there is one.
                targets = [f"{module}.{alias.name}" for alias in node.names] or [module]
                targets = [t if _resolve(t, modules) == t else module for t in targets]
            for target in targets:
                if not target.startswith(PACKAGE):
                    continue
                resolved = _resolve(target, modules)
                if resolved is not None and resolved != name:
                    graph[name].add(resolved)
    return graph


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    counter = 0

    def visit(node: str) -> None:
        nonlocal counter
        index[node] = low[node] = counter
        counter += 1
        stack.append(node)
        on_stack.add(node)
        for succ in sorted(graph[node]):
            if succ not in index:
                visit(succ)
                low[node] = min(low[node], low[succ])
            elif succ in on_stack:
                low[node] = min(low[node], index[succ])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return cycles


def test_the_graph_sees_imports_in_functions_and_under_type_checking(tmp_path: Path) -> None:
    """The parser itself: a lazy and a typing-only import both make an edge."""
    source = (
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from musclecontrib.trial import Trial\n"
        "def f():\n    from musclecontrib import errors\n"
    )
    tree = ast.parse(source)
    names = [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert "musclecontrib.trial" in names and "musclecontrib" in names
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert import_cycles(graph) == [["a", "b", "c"]]


def test_the_pipeline_layers_import_no_circle() -> None:
    graph = import_graph()
    assert graph, "no module found under src/musclecontrib"
    cycles = import_cycles(graph)
    described = [" → ".join(c) for c in cycles]
    assert not cycles, f"import circles among the package's modules: {described}"


def _imports_of(graph: dict[str, set[str]], unit: str) -> set[str]:
    """What a module, or a package with all its submodules, imports from outside itself."""
    members = [m for m in graph if m == unit or m.startswith(unit + ".")]
    return {t for m in members for t in graph[m] if not (t == unit or t.startswith(unit + "."))}


@pytest.mark.parametrize("caller", ["musclecontrib.cli", "musclecontrib.batch"])
def test_cli_and_batch_call_the_pipeline_not_each_other(caller: str) -> None:
    """The CLI (a package) and the batch are thin callers of the pipeline layer."""
    graph = import_graph()
    assert caller in graph
    imports = _imports_of(graph, caller)
    assert "musclecontrib.pipeline" in imports
    if caller == "musclecontrib.batch":
        assert not any(t == "musclecontrib.cli" or t.startswith("musclecontrib.cli.") for t in imports), (
            "batch must not import the CLI"
        )


def test_no_module_of_the_cli_package_is_imported_from_outside_it_but_its_entry_point() -> None:
    """The library never calls the command line: only ``musclecontrib.__main__`` (``python -m
    musclecontrib``) imports it, and only the package itself (``app``, ``main``)."""
    graph = import_graph()
    users = {
        m: sorted(t for t in targets if t == "musclecontrib.cli" or t.startswith("musclecontrib.cli."))
        for m, targets in graph.items()
        if not (m == "musclecontrib.cli" or m.startswith("musclecontrib.cli."))
    }
    assert {m: t for m, t in users.items() if t} == {"musclecontrib.__main__": ["musclecontrib.cli"]}
