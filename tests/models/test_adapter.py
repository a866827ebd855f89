"""OfficialForward: the model in the (outputs, refined_depth) form that DDR-Net's official train.py unpacks."""

import pytest
import torch
import torch.nn.functional as F

from mvsblocks.geometry import cameras_to_casmvsnet
from mvsblocks.losses import clamp_refined_depth
from mvsblocks.models import DDRNet, DDRNetConfig, OfficialForward, official_outputs
from tests.models._toy import toy_inputs

CONFIG = DDRNetConfig(num_hypotheses=(16, 8, 8))


def _official_ddr_loss(inputs, refine_depth_map, depth_gt_ms, mask_ms, dlossw, beta=(3.0, 0.0)):
    """A naive restatement of the official ddr_loss: Σ α_k smoothL1(depth_k) + Σ β_k smoothL1(refined_k)."""
    total = 0.0
    for index, key in enumerate(sorted(k for k in inputs if k.startswith("stage"))):
        mask = mask_ms[key] > 0.5
        gt = depth_gt_ms[key]
        total = total + dlossw[index] * F.smooth_l1_loss(inputs[key]["depth"][mask], gt[mask])
        if index < len(refine_depth_map):
            total = total + beta[index] * F.smooth_l1_loss(refine_depth_map[index][mask], gt[mask])
    return total


@pytest.fixture(scope="module")
def run():
    torch.manual_seed(0)
    model = DDRNet(CONFIG).eval()
    imgs, cams, dv = toy_inputs(H=32, W=32)
    proj = cameras_to_casmvsnet(cams, CONFIG.stage_scales)
    with torch.no_grad():
        outputs, refined_depth = OfficialForward(model)(imgs, proj, dv)
        out = model(imgs, proj, dv)
    return model, out, outputs, refined_depth


def test_the_official_unpacking_and_keys(run):
    _, out, outputs, refined_depth = run
    assert isinstance(outputs, dict) and all(isinstance(outputs[f"stage{k}"], dict) for k in (1, 2, 3))
    assert torch.equal(outputs["depth"], out.depth) and torch.equal(outputs["stage3"]["depth"], out.depth)
    assert set(outputs["stage1"]) == {
        "depth",
        "photometric_confidence",
        "prob_volume",
        "depth_values",
        "uncertaintyMap",
    }
    assert "uncertaintyMap" not in outputs["stage3"] and torch.equal(
        outputs["stage2"]["range_lo"], out.stages[1].range_lo
    )
    assert [tuple(r.shape) for r in refined_depth] == [(1, 8, 8), (1, 16, 16)]


def test_refined_depths_are_the_clamped_volumes_of_the_next_ranges(run):
    _, out, _, refined_depth = run
    for k in range(2):
        stage, following = out.stages[k], out.stages[k + 1]
        expected = clamp_refined_depth(stage.probability, stage.hypotheses, following.range_lo, following.range_hi)
        assert torch.equal(refined_depth[k], expected)


def test_the_official_loss_form_gives_the_library_loss(run):
    model, out, outputs, refined_depth = run
    gt = {f"stage{k + 1}": s.depth + 5.0 * torch.rand_like(s.depth) for k, s in enumerate(out.stages)}
    mask = {k: (torch.rand_like(v) > 0.2).float() for k, v in gt.items()}
    official = _official_ddr_loss(outputs, refined_depth, gt, mask, dlossw=(0.5, 1.0, 2.0))
    mine, _ = model.loss()(out, gt, mask)
    assert float(mine) == pytest.approx(float(official), rel=1e-6)


def test_shares_the_parameters_and_loads_official_keys(run):
    model, *_ = run
    adapter = OfficialForward(model)
    assert adapter.state_dict().keys() == model.state_dict().keys()
    adapter.load_state_dict(model.official_state_dict())
    assert adapter.model is model and adapter.train().training and model.training
    model.eval()
    with pytest.raises(TypeError, match="`model` must be a DDRNet"):
        OfficialForward(torch.nn.Identity())
    with pytest.raises(TypeError, match="`out` must be a DDRNetOutput"):
        official_outputs({"stage1": {}})
