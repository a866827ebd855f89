"""The losses refuse hypotheses, bounds and targets that are not real numbers, and shapes that disagree."""

from __future__ import annotations

import pytest
import torch

from mvsblocks.losses import ClampRefinedDepthLoss, MultiStageDepthLoss, clamp_refined_depth, masked_smooth_l1

P = torch.softmax(torch.randn(1, 8, 2, 2), dim=1)
L = torch.linspace(1.0, 8.0, 8).view(1, 8, 1, 1).expand(1, 8, 2, 2).contiguous()
LO, HI = torch.full((1, 2, 2), 2.0), torch.full((1, 2, 2), 6.0)


@pytest.mark.parametrize(
    "hypotheses", [L.bool(), L.long(), L.to(torch.complex64), L[:, :, 0, 0].int()], ids=["bool", "int", "complex", "BD"]
)
def test_hypotheses_must_be_real_floating_point(hypotheses):
    with pytest.raises(TypeError, match=r"`hypotheses` must be a floating-point tensor, got dtype"):
        clamp_refined_depth(P, hypotheses, LO, HI)
    with pytest.raises(TypeError, match="`hypotheses` must be a floating-point tensor"):
        ClampRefinedDepthLoss()(P, hypotheses, LO, HI, torch.full((1, 2, 2), 4.0), torch.ones(1, 2, 2))


def test_the_multistage_loss_refuses_them_too():
    gt = {"stage1": torch.full((1, 2, 2), 4.0), "stage2": torch.full((1, 2, 2), 4.0)}
    mask = {k: torch.ones(1, 2, 2) for k in gt}
    stage = {"depth": torch.full((1, 2, 2), 3.0), "probability": P, "hypotheses": L.bool()}
    outputs = {"stage1": stage, "stage2": {"depth": torch.full((1, 2, 2), 3.0), "range_lo": LO, "range_hi": HI}}
    with pytest.raises(TypeError, match="`hypotheses` must be a floating-point tensor, got dtype torch.bool"):
        MultiStageDepthLoss(dlossw=(1.0, 1.0))(outputs, gt, mask)


def test_bounds_must_be_real_floating_point_and_match_the_volume():
    with pytest.raises(TypeError, match="`lo` must be a floating-point tensor, got dtype torch.int64"):
        clamp_refined_depth(P, L, LO.long(), HI)
    with pytest.raises(TypeError, match="`hi` must be a floating-point tensor, got dtype torch.complex64"):
        clamp_refined_depth(P, L, LO, HI.to(torch.complex64))
    with pytest.raises(ValueError, match=r"`hypotheses` must have the shape of `probability`"):
        clamp_refined_depth(P.expand(2, 8, 2, 2), L, LO.expand(2, 2, 2), HI.expand(2, 2, 2))
    with pytest.raises(ValueError, match=r"`hypotheses` has B=1 at dim 0 but `probability` has B=2"):
        clamp_refined_depth(P.expand(2, 8, 2, 2), L[:, :, 0, 0], LO.expand(2, 2, 2), HI.expand(2, 2, 2))


def test_targets_are_real_numbers_and_integer_depths_are_upcast():
    est = torch.full((1, 2, 2), 3.0)
    ones = torch.ones(1, 2, 2)
    with pytest.raises(TypeError, match="`target` must be a real number tensor"):
        masked_smooth_l1(est, torch.full((1, 2, 2), 4.0).to(torch.complex64), ones)
    with pytest.raises(TypeError, match="`target` must be a real number tensor"):
        masked_smooth_l1(est, ones.bool(), ones)
    with pytest.raises(TypeError, match="`mask` must be a bool or real number tensor"):
        masked_smooth_l1(est, ones, ones.to(torch.complex64))
    # integer depths (e.g. millimetres in a uint16 map) are upcast: the float value, documented
    assert masked_smooth_l1(est, torch.full((1, 2, 2), 4, dtype=torch.int32), ones).item() == 0.5
