"""Every docstring ``Example:`` in the library runs and prints what it shows."""

import doctest
import importlib
import pkgutil

import pytest

import mvsblocks

MODULES = sorted(
    name for _, name, _ in pkgutil.walk_packages(mvsblocks.__path__, "mvsblocks.") if not name.endswith("__main__")
)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    globs = {"torch": importlib.import_module("torch"), **vars(module)}
    for test in finder.find(module, name, globs=globs):
        runner.run(test)
    assert runner.failures == 0, f"{runner.failures} docstring example(s) failed in {name}"
