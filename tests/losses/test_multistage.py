import warnings

import pytest
import torch
import torch.nn.functional as F

from mvsblocks import MultiStageDepthLoss, cas_mvsnet_loss, clamp_refined_depth, refined_depths
from tests.models.reference import golden as load_golden


@pytest.fixture(scope="module")
def golden():
    return load_golden()  # vendored under tests/models/reference; a missing file fails


def _official_stage_dicts(golden, kind):
    return {k: dict(v) for k, v in golden[kind]["stages"].items()}


def test_golden_casmvsnet_loss(golden):
    loss = golden["casmvsnet"]["loss"]
    total, last = cas_mvsnet_loss(
        _official_stage_dicts(golden, "casmvsnet"), loss["depth_gt_ms"], loss["mask_ms"], dlossw=[0.5, 1.0, 2.0]
    )
    assert total.item() == pytest.approx(loss["total"].item(), rel=1e-5)
    assert last.item() == pytest.approx(loss["last_stage"].item(), rel=1e-5)


def test_golden_ddrnet_loss_from_refined_key(golden):
    loss = golden["ddrnet"]["loss"]
    outputs = _official_stage_dicts(golden, "ddrnet")
    outputs["stage1"]["refined_depth"] = golden["ddrnet"]["refined_depth_stage1"]
    total, _ = MultiStageDepthLoss()(outputs, loss["depth_gt_ms"], loss["mask_ms"])
    assert total.item() == pytest.approx(loss["total"].item(), rel=1e-5)
    total, last = cas_mvsnet_loss(outputs, loss["depth_gt_ms"], loss["mask_ms"], dlossw=[0.5, 1.0, 2.0])
    assert total.item() == pytest.approx(loss["total"].item(), rel=1e-5)
    assert last.item() == pytest.approx(loss["last_stage"].item(), rel=1e-5)


def _toy(seed=0, empty_stage=None):
    g = torch.Generator().manual_seed(seed)
    sizes = {"stage1": (4, 5), "stage2": (8, 10), "stage3": (16, 20)}
    outputs, gt, mask = {}, {}, {}
    for k, (h, w) in sizes.items():
        outputs[k] = {"depth": 600 + 5 * torch.randn(2, h, w, generator=g)}
        gt[k] = 600 + 5 * torch.randn(2, h, w, generator=g)
        mask[k] = (torch.rand(2, h, w, generator=g) > 0.3).float()
        if k == empty_stage:
            mask[k].zero_()
    return outputs, gt, mask


def test_matches_naive_casmvsnet_loss():
    outputs, gt, mask = _toy()
    expected = 0.0
    for w, k in zip([0.5, 1.0, 2.0], ["stage1", "stage2", "stage3"]):
        m = mask[k] > 0.5
        last = F.smooth_l1_loss(outputs[k]["depth"][m], gt[k][m])
        expected = expected + w * last
    total, last_loss = cas_mvsnet_loss(outputs, gt, mask, dlossw=[0.5, 1.0, 2.0])
    assert torch.allclose(total, expected) and torch.allclose(last_loss, last)


def test_refined_terms_computed_from_the_next_stage_range():
    """Stage 1's refined depth clamps its volume to the range stage 2 sampled (which stage 2 carries)."""
    outputs, gt, mask = _toy()
    p = torch.softmax(torch.randn(2, 8, 4, 5), 1)
    hyp = torch.linspace(560, 640, 8).view(1, 8, 1, 1).expand(2, 8, 4, 5)
    lo, hi = torch.full((2, 4, 5), 580.0), torch.full((2, 4, 5), 620.0)
    outputs["stage1"].update(prob_volume=p, depth_values=hyp)
    outputs["stage2"].update(range_lo=lo, range_hi=hi)
    plain, _ = MultiStageDepthLoss(refined_weights=())(outputs, gt, mask)
    with_refined, _ = MultiStageDepthLoss()(outputs, gt, mask)
    refined = clamp_refined_depth(p, hyp, lo, hi)
    m = mask["stage1"] > 0.5
    assert torch.allclose(with_refined - plain, 3.0 * F.smooth_l1_loss(refined[m], gt["stage1"][m]))
    computed = refined_depths(outputs)
    assert torch.equal(computed[0], refined) and computed[1] is None and computed[2] is None


def test_a_refined_weight_without_a_range_warns_once():
    outputs, gt, mask = _toy()
    loss = MultiStageDepthLoss()  # β = (3, 0), but no stage carries a range
    with pytest.warns(UserWarning, match=r"\['stage1'\] have a refined weight"):
        total, _ = loss(outputs, gt, mask)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        again, _ = loss(outputs, gt, mask)  # once per loss
        plain, _ = MultiStageDepthLoss(refined_weights=())(outputs, gt, mask)
        casmvsnet, _ = cas_mvsnet_loss(outputs, gt, mask, dlossw=[0.5, 1.0, 2.0])  # the drop-in: no range anywhere
    assert torch.equal(total, plain) and torch.equal(again, plain) and torch.equal(casmvsnet, plain)
    with pytest.warns(UserWarning, match="have a refined weight"):  # an explicit β is checked
        cas_mvsnet_loss(outputs, gt, mask, dlossw=[0.5, 1.0, 2.0], refined_weights=(3.0, 0.0))


def test_empty_mask_stage_contributes_zero_not_nan():
    outputs, gt, mask = _toy(empty_stage="stage2")
    for v in outputs.values():
        v["depth"].requires_grad_()
    total, _ = MultiStageDepthLoss()(outputs, gt, mask)
    assert torch.isfinite(total)
    total.backward()
    assert outputs["stage2"]["depth"].grad.abs().sum() == 0


def test_bad_call_form():
    outputs, gt, mask = _toy()
    with pytest.raises(TypeError, match="mask_ms"):
        MultiStageDepthLoss()(outputs, gt)
    with pytest.raises(TypeError, match="expected loss"):
        MultiStageDepthLoss()(outputs, gt, [mask])
    with pytest.raises(ValueError, match="per-stage entries"):
        MultiStageDepthLoss()({"depth": torch.zeros(1)}, gt, mask)


def test_default_stage_weights_of_the_function_and_the_module():
    """cas_mvsnet_loss without dlossw weighs every stage 1 (CasMVSNet's function); the module uses α = (0.5, 1, 2)."""
    gen = torch.Generator().manual_seed(0)
    gt = {f"stage{i}": torch.rand(2, 4, 5, generator=gen) + 1.0 for i in (1, 2, 3)}
    mask = {k: (torch.rand(2, 4, 5, generator=gen) > 0.3).float() for k in gt}
    outputs = {k: {"depth": v + torch.randn(v.shape, generator=gen)} for k, v in gt.items()}
    per_stage = [F.smooth_l1_loss(outputs[k]["depth"][mask[k] > 0.5], gt[k][mask[k] > 0.5]) for k in gt]
    total, last = cas_mvsnet_loss(outputs, gt, mask)
    torch.testing.assert_close(total, sum(per_stage))
    torch.testing.assert_close(last, per_stage[-1])
    total, _ = MultiStageDepthLoss()(outputs, gt, mask)
    torch.testing.assert_close(total, 0.5 * per_stage[0] + per_stage[1] + 2.0 * per_stage[2])
