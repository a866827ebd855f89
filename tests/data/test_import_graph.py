"""The modules of mvsblocks.data: no import cycles, no imports of another module's private names, ``__all__``."""

import ast
import importlib
import pkgutil
from pathlib import Path

import pytest

import mvsblocks.data

PACKAGE = "mvsblocks.data"
ROOT = Path(mvsblocks.data.__file__).parent


def _modules():
    """Every module under mvsblocks.data, as ``{dotted name: source path}``."""
    modules = {PACKAGE: ROOT / "__init__.py"}
    for info in pkgutil.walk_packages([str(ROOT)], PACKAGE + "."):
        relative = info.name[len(PACKAGE) + 1 :].replace(".", "/")
        path = ROOT / relative / "__init__.py" if info.ispkg else ROOT / f"{relative}.py"
        modules[info.name] = path
    return modules


MODULES = _modules()


def _module_level_imports(path):
    """``(module, [names])`` of every import statement outside functions (those run at import time)."""
    found = []

    def visit(node):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                continue
            if isinstance(child, ast.Import):
                found.extend((alias.name, []) for alias in child.names)
            elif isinstance(child, ast.ImportFrom) and child.level == 0 and child.module:
                found.append((child.module, [alias.name for alias in child.names]))
            visit(child)

    visit(ast.parse(path.read_text(encoding="utf-8")))
    return found


def _edges(name):
    """The mvsblocks.data modules that importing ``name`` imports by name (a ``from pkg import sub`` counts)."""
    targets = set()
    for module, names in _module_level_imports(MODULES[name]):
        if module in MODULES:
            targets.add(module)
        targets.update(f"{module}.{item}" for item in names if f"{module}.{item}" in MODULES)
    targets.discard(name)
    return targets


def test_the_walk_finds_the_data_modules():
    assert {"mvsblocks.data.mvs_dataset", "mvsblocks.data.io.colmap", "mvsblocks.data.synthetic.export"} <= set(MODULES)


def test_no_import_cycles():
    graph = {name: _edges(name) for name in MODULES}
    state = {}

    def visit(name, path):
        state[name] = "open"
        for target in sorted(graph[name]):
            if state.get(target) == "open":
                cycle = [*path[path.index(target) :], target]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if target not in state:
                visit(target, [*path, target])
        state[name] = "done"

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_private_names_from_other_modules(name):
    private = [
        f"{module}.{item}"
        for module, names in _module_level_imports(MODULES[name])
        if module.startswith("mvsblocks")
        for item in names
        if item.startswith("_")
    ]
    assert not private, f"{name} imports private names {private}"


@pytest.mark.parametrize("name", sorted(MODULES))
def test_docstring_and_all(name):
    module = importlib.import_module(name)
    assert module.__doc__, f"{name} has no module docstring"
    assert isinstance(module.__all__, list) and module.__all__, f"{name} defines no __all__"
    missing = [item for item in module.__all__ if not hasattr(module, item)]
    assert not missing, f"{name}.__all__ lists undefined names {missing}"
