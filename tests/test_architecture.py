"""The package's layering (docs/architecture.md): no import cycles, nothing imports the CLI,
the engine writes no files, and no module uses another module's private names."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "gelbots"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(module: str):
    """(imported module, imported names) of every import in ``module``, function-level
    imports included, ``if TYPE_CHECKING:`` blocks left out."""
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    package = module if MODULES[module].name == "__init__.py" else module.rpartition(".")[0]
    skip = {
        id(n)
        for node in ast.walk(tree)
        if isinstance(node, ast.If) and _is_type_checking(node)
        for n in ast.walk(node)
    }
    found = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            found += [(alias.name, (), alias.asname) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{parent}.{base}" if base else parent
            for alias in node.names:
                target = f"{base}.{alias.name}"
                if target in MODULES:  # from gelbots import engine: a module
                    found.append((target, (), alias.asname or alias.name))
                else:
                    found.append((base, (alias.name,), None))
    return [(m, names, bound) for m, names, bound in found if m.split(".")[0] == "gelbots"]


def _graph() -> dict[str, set[str]]:
    graph = {}
    for module in MODULES:
        targets = set()
        for target, _, _ in _imports(module):
            while target not in MODULES and "." in target:
                target = target.rpartition(".")[0]
            if target in MODULES and target != module:
                targets.add(target)
        graph[module] = targets
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in graph[node]:
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                top = stack.pop()
                on_stack.discard(top)
                component.append(top)
                if top == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in graph:
        if node not in index:
            visit(node)
    return found


def test_the_import_graph_has_no_cycle():
    # package __init__ modules re-export their children; a child importing its package's
    # __init__ is not a layering cycle, so edges into an __init__ from below are left out
    graph = {
        m: {t for t in targets if not m.startswith(t + ".")} for m, targets in _graph().items()
    }
    assert _cycles(graph) == []


def test_nothing_imports_the_cli():
    graph = _graph()
    command_line = ("gelbots.cli", "gelbots.__main__")  # __main__: `python -m gelbots`
    offenders = [
        m
        for m, t in graph.items()
        if not m.startswith(command_line) and any(x.startswith("gelbots.cli") for x in t)
    ]
    assert offenders == []


@pytest.mark.parametrize(
    "module", ["gelbots.engine", "gelbots.forces", "gelbots.implicit", "gelbots.lattice"]
)
def test_the_engine_layer_writes_no_files_and_draws_nothing(module):
    graph = _graph()
    assert not [
        t
        for t in graph[module]
        if t.startswith(("gelbots.io", "gelbots.plotting", "gelbots.run", "gelbots.scenarios"))
    ]


def test_no_module_uses_another_modules_private_names():
    offenders = []
    for module in MODULES:
        imports = _imports(module)
        aliases = {bound: target for target, names, bound in imports if not names and bound}
        for target, names, _ in imports:
            offenders += [
                f"{module}: from {target} import {n}"
                for n in names
                if n.startswith("_") and not n.startswith("__")
            ]
        tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in aliases
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
            ):
                offenders.append(f"{module}: {node.value.id}.{node.attr}")
    assert offenders == []
