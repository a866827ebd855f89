"""Mapping-like outputs: keys() lists every field that can be read; optional ones read as None (as officially)."""

import pytest
import torch

from mvsblocks.losses import cas_mvsnet_loss
from mvsblocks.models import DDRNet, DDRNetConfig, StageOutput
from tests.models._toy import toy_inputs

FIELDS = ["depth", "photometric_confidence", "probability", "hypotheses", "uncertainty", "range_lo", "range_hi"]


@pytest.fixture(scope="module")
def out():
    torch.manual_seed(0)
    imgs, cams, dv = toy_inputs(H=32, W=32)
    with torch.no_grad():
        return DDRNet(DDRNetConfig(num_hypotheses=(16, 8, 8))).eval()(imgs, cams, dv)


def test_keys_list_what_can_be_read(out):
    for stage in out.stages:
        assert stage.keys() == FIELDS and list(stage) == FIELDS and len(stage) == len(FIELDS)
        assert [k for k, _ in stage.items()] == FIELDS and len(stage.values()) == len(FIELDS)
        for key in stage.keys():  # every listed key reads, the same value as the attribute  # noqa: SIM118
            assert key in stage and stage[key] is getattr(stage, key)
    assert out.keys() == ["stage1", "stage2", "stage3", *FIELDS]
    assert all(key in out for key in out.keys()) and len(out) == 3 + len(FIELDS)  # noqa: SIM118


@pytest.mark.parametrize("key", ["uncertainty", "uncertaintyMap"])
def test_last_stage_optional_fields_read_as_none(out, key):
    last = out["stage3"]
    assert last[key] is None and out[key] is None and last.get(key) is None
    assert last.get(key, "absent") == "absent"
    assert key in last and out.stages[-1].uncertainty is None


def test_first_stage_has_no_range(out):
    first = out["stage1"]
    assert first["range_lo"] is None and first.get("range_hi", "absent") == "absent"
    assert isinstance(out["stage2"]["range_lo"], torch.Tensor)


def test_present_fields_and_unknown_keys(out):
    first = out["stage1"]
    for key in ("uncertainty", "uncertaintyMap", "prob_volume", "depth_values"):
        assert key in first and isinstance(first[key], torch.Tensor) and first.get(key) is first[key]
    for container, bad in ((out, "stage9"), (out, 3), (out["stage1"], "nope"), (out, "nope")):
        with pytest.raises(KeyError):
            container[bad]
        assert bad not in container
    assert "stage1" in out and "depth" in out


def test_removed_fields_are_gone():
    """The refined depth is a loss quantity (mvsblocks.losses.refined_depths), no output field."""
    t = torch.zeros(1, 2, 2)
    stage = StageOutput(t, t, t[:, None], t[:, None])
    for key in ("refined_depth", "lo", "hi"):
        assert key not in stage.keys()  # noqa: SIM118
        with pytest.raises(KeyError):
            stage[key]


def test_losses_still_read_the_outputs(out):
    gt = {f"stage{k + 1}": s.depth + 1.0 for k, s in enumerate(out.stages)}
    mask = {k: torch.ones_like(v) for k, v in gt.items()}
    total, last = cas_mvsnet_loss(out, gt, mask, dlossw=[0.5, 1.0, 2.0])
    assert torch.isfinite(total) and torch.isfinite(last)
