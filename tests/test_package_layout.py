"""The package's layout: no import cycles (function-level imports included), no imports of another
module's private names, every module importable on its own, a docstring and ``__all__`` everywhere."""

import ast
import importlib
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import mvsblocks

PACKAGE = "mvsblocks"
ROOT = Path(mvsblocks.__file__).parent
#: a file holds one concept, whatever its length; past this, it certainly holds more than one
MAX_LINES = 500


def _modules() -> dict:
    """Every module of the package, as ``{dotted name: source path}``."""
    modules = {PACKAGE: ROOT / "__init__.py"}
    for info in pkgutil.walk_packages([str(ROOT)], PACKAGE + "."):
        relative = info.name[len(PACKAGE) + 1 :].replace(".", "/")
        modules[info.name] = ROOT / relative / "__init__.py" if info.ispkg else ROOT / f"{relative}.py"
    return modules


MODULES = _modules()


def _imports(path: Path) -> list:
    """``(module, [names])`` of every absolute import statement, at module level or inside functions."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.extend((alias.name, []) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path}: relative import (the package imports absolutely)"
            found.append((node.module, [alias.name for alias in node.names]))
    return found


def _edges(name: str) -> set:
    """The package modules that ``name`` imports by name (``from pkg import sub`` counts ``pkg.sub``)."""
    targets = set()
    for module, names in _imports(MODULES[name]):
        submodules = {f"{module}.{item}" for item in names if f"{module}.{item}" in MODULES}
        targets.update(submodules)
        if module in MODULES and (not names or len(submodules) < len(names)):
            targets.add(module)  # a name defined by (or re-exported from) the module itself
    targets.discard(name)
    return targets


def _cycle(graph: dict):
    state: dict = {}

    def visit(name, path):
        state[name] = "open"
        for target in sorted(graph[name]):
            if state.get(target) == "open":
                return [*path[path.index(target) :], target]
            if target not in state:
                found = visit(target, [*path, target])
                if found:
                    return found
        state[name] = "done"
        return None

    for name in sorted(graph):
        if name not in state:
            found = visit(name, [name])
            if found:
                return found
    return None


def test_the_walk_finds_every_layer():
    expected = {
        "mvsblocks.models.stage",
        "mvsblocks.ranges.registry",
        "mvsblocks.apps.training.loop",
        "mvsblocks.apps.cli",
    }
    assert expected <= set(MODULES)


def test_the_cycle_finder_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_no_import_cycles():
    cycle = _cycle({name: _edges(name) for name in MODULES})
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_private_names_from_other_modules(name):
    private = [
        f"{module}.{item}"
        for module, names in _imports(MODULES[name])
        if module.startswith(PACKAGE)
        for item in names
        if item.startswith("_")
    ]
    assert not private, f"{name} imports private names {private}"


@pytest.mark.parametrize("name", sorted(MODULES))
def test_docstring_all_and_size(name):
    source = MODULES[name].read_text(encoding="utf-8")
    assert ast.get_docstring(ast.parse(source)), f"{name} has no module docstring"
    if not name.endswith("__main__"):  # importing __main__ would run the command
        module = importlib.import_module(name)
        assert isinstance(module.__all__, list), f"{name} defines no __all__ list"
        missing = [item for item in module.__all__ if not hasattr(module, item)]
        assert not missing, f"{name}.__all__ lists undefined names {missing}"
    lines = len(source.splitlines())
    assert lines <= MAX_LINES, f"{name} has {lines} lines; it holds more than one concept"


def test_every_module_imports_on_its_own():
    """One fresh interpreter; before each module, every mvsblocks module is dropped from sys.modules."""
    names = [n for n in sorted(MODULES) if not n.endswith("__main__")]
    script = (
        "import importlib, sys, warnings\n"
        "warnings.simplefilter('ignore', DeprecationWarning)\n"
        "failed = []\n"
        f"for name in {names!r}:\n"
        "    for loaded in [m for m in sys.modules if m == 'mvsblocks' or m.startswith('mvsblocks.')]:\n"
        "        del sys.modules[loaded]\n"
        "    try:\n"
        "        importlib.import_module(name)\n"
        "    except Exception as error:\n"
        "        failed.append(f'{name}: {error!r}')\n"
        "print('\\n'.join(failed))\n"
        "sys.exit(1 if failed else 0)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr[-2000:]


#: The building blocks, and the applications built from them (all under ``mvsblocks.apps``): a block never
#: imports an application. (``settings``, ``interfaces`` and ``profiling`` are shared infrastructure.)
BLOCKS = ("geometry", "cost", "regression", "ranges", "losses", "nn", "models", "validation")
APPLICATIONS = ("apps",)
#: The layers beside the blocks (file formats, datasets, the renderer, fusion, metrics, classical baselines).
BESIDE = ("io", "data", "synthetic", "fusion", "metrics", "baselines")
#: The top-level modules: the blocks, the layers beside them, the applications and the shared infrastructure.
TOP_LEVEL = {*BLOCKS, *BESIDE, *APPLICATIONS, "settings", "interfaces", "profiling", "weights", "__main__"}


def _layer(name: str, layers: tuple) -> bool:
    parts = name.split(".")
    return len(parts) > 1 and parts[1] in layers


def test_the_layer_rule_sees_an_upward_import():
    assert _layer("mvsblocks.models.stage", BLOCKS) and _layer("mvsblocks.apps.training.loop", APPLICATIONS)
    assert not _layer("mvsblocks", BLOCKS) and not _layer("mvsblocks.io", APPLICATIONS)


@pytest.mark.parametrize("name", sorted(n for n in MODULES if _layer(n, BLOCKS)))
def test_blocks_import_no_applications(name):
    upward = sorted(target for target in _edges(name) if _layer(target, APPLICATIONS))
    assert not upward, f"the block {name} imports applications {upward}"


def test_no_deprecation_machinery():
    """The package is unreleased: no deprecated aliases, shims or warnings (see CHANGELOG's Removed)."""
    words = ("DeprecationWarning", "FutureWarning", "PendingDeprecationWarning", "deprecated")
    found = [
        f"{path.relative_to(ROOT)}: {word}"
        for path in sorted(ROOT.rglob("*.py"))
        for word in words
        if word.lower() in path.read_text(encoding="utf-8").lower()
    ]
    assert not found, "deprecation machinery: " + ", ".join(found)


@pytest.mark.parametrize("name", sorted(n for n in MODULES if _layer(n, BESIDE)))
def test_layers_beside_the_blocks_import_no_applications(name):
    upward = sorted(target for target in _edges(name) if _layer(target, APPLICATIONS))
    assert not upward, f"{name} imports applications {upward}"


def test_the_top_level_holds_only_the_declared_layers():
    """An application module added at the top level (``mvsblocks/train.py``) fails here: it belongs in apps/."""
    entries = [p for p in ROOT.iterdir() if p.name == "__main__.py" or not p.name.startswith(("_", "."))]
    found = {p.stem if p.is_file() else p.name for p in entries if p.suffix in {".py", ""}}
    assert found - TOP_LEVEL == set(), f"undeclared top-level modules {sorted(found - TOP_LEVEL)}"
