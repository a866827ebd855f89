"""The deprecated data names still work, warn, and give what their replacements give."""

import importlib
import sys

import pytest
import torch

import mvsblocks.data.synthetic as synthetic
import mvsblocks.data.synthetic.sample as sample_module
from mvsblocks.data.synthetic import covering_depth_values


@pytest.mark.parametrize("module", [synthetic, sample_module], ids=["synthetic", "synthetic.sample"])
def test_old_synthetic_make_depth_values_warns_and_matches_covering_depth_values(module):
    depth = torch.tensor([[500.0, 640.0], [0.0, 700.0]])
    mask = depth > 0
    for args in [(depth, mask, 5), (depth, mask, 16, None, 0.1), (depth, mask, 8, 2.5, 0.0, 450.0)]:
        with pytest.warns(DeprecationWarning, match="covering_depth_values"):
            old = module.make_depth_values(*args)
        torch.testing.assert_close(old, covering_depth_values(*args), rtol=0, atol=0)
    with pytest.warns(DeprecationWarning, match="covering_depth_values"):
        keywords = module.make_depth_values(depth, mask, num_depth=6, depth_interval=None, margin=0.0, depth_min=None)
    torch.testing.assert_close(keywords, torch.linspace(500.0, 700.0, 6), rtol=0, atol=1e-4)


def test_synthetic_layout_module_warns_and_reexports(monkeypatch):
    name = "mvsblocks.data.synthetic_layout"
    monkeypatch.delitem(sys.modules, name, raising=False)
    with pytest.warns(DeprecationWarning, match="import write_synthetic_scenes from mvsblocks.data.synthetic"):
        shim = importlib.import_module(name)
    assert shim.write_synthetic_scenes is synthetic.write_synthetic_scenes
    assert shim.__all__ == ["write_synthetic_scenes"]
