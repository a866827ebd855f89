"""Optional stage outputs read as None (like the official dicts); `in`, keys() and items() list only tensors."""

import pytest
import torch

from mvsblocks.losses import cas_mvsnet_loss
from mvsblocks.models import DDRNet, DDRNetConfig
from tests.models._toy import toy_inputs


@pytest.fixture(scope="module")
def out():
    torch.manual_seed(0)
    imgs, cams, dv = toy_inputs(H=32, W=32)
    with torch.no_grad():
        return DDRNet(DDRNetConfig(num_hypotheses=(16, 8, 8))).eval()(imgs, cams, dv)


@pytest.mark.parametrize("key", ["uncertainty", "uncertaintyMap", "lo", "hi", "refined_depth"])
def test_last_stage_optional_fields_read_as_none(out, key):
    last = out["stage3"]
    assert last[key] is None and out[key] is None and last.get(key) is None
    assert last.get(key, "absent") == "absent"
    assert key not in last and key not in list(last.keys()) and key not in dict(last.items())
    assert out.stages[-1].uncertainty is None


def test_present_fields_and_unknown_keys(out):
    first = out["stage1"]
    for key in ("uncertainty", "uncertaintyMap", "lo", "hi", "refined_depth", "prob_volume", "depth_values"):
        assert key in first and isinstance(first[key], torch.Tensor) and first.get(key) is first[key]
    assert all(isinstance(v, torch.Tensor) for _, v in out["stage3"].items())
    for container, bad in ((out, "stage9"), (out, 3), (out["stage1"], "nope"), (out, "nope")):
        with pytest.raises(KeyError):
            container[bad]
    assert "stage1" in out and "depth" in out and "uncertainty" not in out


def test_losses_still_read_the_outputs(out):
    gt = {f"stage{k + 1}": s.depth + 1.0 for k, s in enumerate(out.stages)}
    mask = {k: torch.ones_like(v) for k, v in gt.items()}
    total, last = cas_mvsnet_loss(out, gt, mask, dlossw=[0.5, 1.0, 2.0])
    assert torch.isfinite(total) and torch.isfinite(last)
