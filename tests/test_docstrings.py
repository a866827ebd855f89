"""Every docstring ``Example:`` in the library runs and prints what it shows.

Only modules that have examples are run (an example marked ``# doctest: +SKIP`` does not count).
``EXAMPLE_MODULES`` lists the ones that must keep theirs (a listed module without examples fails);
modules whose docstrings gain examples are found and run too.
"""

import doctest
import importlib
import pkgutil
import warnings

import pytest

import mvsblocks

EXAMPLE_MODULES = (
    "mvsblocks.baselines.plane_sweep",
    "mvsblocks.cost.fused",
    "mvsblocks.cost.module",
    "mvsblocks.cost.volume",
    "mvsblocks.data.image_fit",
    "mvsblocks.io.cams",
    "mvsblocks.io.colmap_model",
    "mvsblocks.io.images",
    "mvsblocks.io.layout",
    "mvsblocks.io.pair",
    "mvsblocks.io.pfm",
    "mvsblocks.data.mvs_dataset",
    "mvsblocks.data.mvs_samples",
    "mvsblocks.synthetic.dataset",
    "mvsblocks.synthetic.primitives",
    "mvsblocks.synthetic.raycast",
    "mvsblocks.synthetic.render",
    "mvsblocks.synthetic.rigs",
    "mvsblocks.synthetic.sample",
    "mvsblocks.synthetic.scene",
    "mvsblocks.synthetic.textures",
    "mvsblocks.geometry.cameras",
    "mvsblocks.geometry.homography",
    "mvsblocks.geometry.points",
    "mvsblocks.losses.clamp_refined",
    "mvsblocks.losses.masked",
    "mvsblocks.losses.multistage",
    "mvsblocks.metrics.depth",
    "mvsblocks.models.builders",
    "mvsblocks.models.config",
    "mvsblocks.models.ddrnet",
    "mvsblocks.models.official",
    "mvsblocks.models.official_keys",
    "mvsblocks.models.stage",
    "mvsblocks.nn.fpn",
    "mvsblocks.nn.kernels",
    "mvsblocks.nn.layers",
    "mvsblocks.nn.unet3d",
    "mvsblocks.ranges.registry",
    "mvsblocks.ranges.rem",
    "mvsblocks.ranges.samplers",
    "mvsblocks.ranges.scene",
    "mvsblocks.regression.confidence",
    "mvsblocks.regression.soft_argmin",
    "mvsblocks.settings",
    "mvsblocks.apps.training.config",
    "mvsblocks.apps.training.options",
)

FINDER = doctest.DocTestFinder(exclude_empty=True)


def _examples(name: str) -> list[doctest.DocTest]:
    module = importlib.import_module(name)
    globs = {"torch": importlib.import_module("torch"), **vars(module)}
    return [test for test in FINDER.find(module, name, globs=globs) if any(map(_runs, test.examples))]


def _runs(example: doctest.Example) -> bool:
    return not example.options.get(doctest.SKIP, False)


def _modules_with_examples() -> list[str]:
    names = {name for _, name, _ in pkgutil.walk_packages(mvsblocks.__path__, "mvsblocks.")}
    found = set(EXAMPLE_MODULES)
    for name in sorted(names - found):
        if name.endswith("__main__"):
            continue
        try:
            with warnings.catch_warnings():  # importing a deprecated module warns; it is only looked at here
                warnings.simplefilter("ignore", DeprecationWarning)
                if _examples(name):
                    found.add(name)
        except Exception:  # an import error is reported by the test of that module
            found.add(name)
    return sorted(found)


@pytest.mark.parametrize("name", _modules_with_examples())
def test_docstring_examples(name):
    tests = _examples(name)
    assert tests, f"{name} is listed in EXAMPLE_MODULES but has no docstring examples"
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in tests:
        runner.run(test)
    assert runner.tries > 0, f"no example of {name} ran"
    assert runner.failures == 0, f"{runner.failures} docstring example(s) failed in {name}"
