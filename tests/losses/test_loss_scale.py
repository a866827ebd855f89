"""Depth losses measured in a per-pixel unit (``scale``, ``scale_ms``) against a naive per-pixel loop."""

from __future__ import annotations

import pytest
import torch

from mvsblocks.losses import MultiStageDepthLoss, masked_smooth_l1


def _naive(estimate, target, mask, beta, scale):
    """Mean over valid pixels (mask, finite positive gt, finite positive scale) of smooth-L1(error / scale)."""
    terms = []
    for e, t, m, s in zip(
        estimate.flatten().tolist(), target.flatten().tolist(), mask.flatten().tolist(), scale.flatten().tolist()
    ):
        if m > 0.5 and t > 0 and t < float("inf") and 0 < s < float("inf"):
            x = abs(e - t) / s
            terms.append(0.5 * x * x / beta if x < beta else x - 0.5 * beta)
    return sum(terms) / len(terms) if terms else 0.0


def _case(seed: int):
    gen = torch.Generator().manual_seed(seed)
    target = 100.0 + 50.0 * torch.rand(2, 4, 5, generator=gen, dtype=torch.float64)
    estimate = target + 8.0 * torch.randn(2, 4, 5, generator=gen, dtype=torch.float64)
    scale = 0.5 + 4.0 * torch.rand(2, 4, 5, generator=gen, dtype=torch.float64)
    scale[0, 0, :3] = torch.tensor([float("inf"), 0.0, -1.0])  # not a unit: left out
    target[1, 2, 1] = float("nan")  # no ground truth
    mask = torch.ones(2, 4, 5)
    mask[1, 3] = 0.0
    return estimate, target, mask, scale


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("beta", [0.5, 1.0, 3.0])
def test_scaled_loss_matches_a_naive_loop(seed, beta):
    estimate, target, mask, scale = _case(seed)
    got = masked_smooth_l1(estimate, target, mask, beta, scale)
    assert float(got) == pytest.approx(_naive(estimate, target, mask, beta, scale), rel=1e-12)


def test_a_unit_scale_is_the_depth_loss_and_the_loss_is_unit_free():
    estimate, target, mask, _ = _case(3)
    ones = torch.ones_like(target)
    torch.testing.assert_close(
        masked_smooth_l1(estimate, target, mask, 1.0, ones), masked_smooth_l1(estimate, target, mask)
    )
    scale = 0.5 + torch.rand(target.shape, generator=torch.Generator().manual_seed(4), dtype=torch.float64)
    reference = masked_smooth_l1(estimate, target, mask, 1.0, scale)
    for c in (1e-3, 7.0, 1e4):  # the same scene in other length units: the same loss in pixels
        torch.testing.assert_close(masked_smooth_l1(c * estimate, c * target, mask, 1.0, c * scale), reference)


def test_the_gradient_is_the_sign_over_the_unit():
    target = torch.full((1, 1, 4), 10.0)
    estimate = (target + torch.tensor([[[3.0, -3.0, 5.0, 1.0]]])).requires_grad_()
    scale = torch.tensor([[[1.0, 2.0, 0.5, float("inf")]]])
    masked_smooth_l1(estimate, target, torch.ones(1, 1, 4), 0.0, scale).backward()
    # L1 of error / scale over the 3 valid pixels: d/d estimate = sign / (3 scale), 0 at the left-out pixel
    torch.testing.assert_close(estimate.grad, torch.tensor([[[1 / 3, -1 / 6, 2 / 3, 0.0]]]))


def test_no_usable_unit_gives_zero_with_a_graph():
    estimate = torch.ones(1, 2, 2, requires_grad=True)
    loss = masked_smooth_l1(
        estimate, torch.full((1, 2, 2), 3.0), torch.ones(1, 2, 2), scale=torch.full((1, 2, 2), float("inf"))
    )
    loss.backward()
    assert float(loss.detach()) == 0.0 and torch.equal(estimate.grad, torch.zeros(1, 2, 2))


def test_bad_scales_are_refused_by_name():
    x = torch.ones(1, 2, 2)
    with pytest.raises(ValueError, match=r"`scale` \(1, 2\) must have the shape of `estimate` \(1, 2, 2\)"):
        masked_smooth_l1(x, x, x, scale=torch.ones(1, 2))
    with pytest.raises(TypeError, match="`scale` must be a floating-point tensor"):
        masked_smooth_l1(x, x, x, scale=torch.ones(1, 2, 2, dtype=torch.int64))


def _stages():
    gen = torch.Generator().manual_seed(5)
    gt, mask, scale, outputs, refined = {}, {}, {}, {}, []
    for index, size in enumerate(((2, 3), (4, 6), (8, 12))):
        key = f"stage{index + 1}"
        gt[key] = 50.0 + 10.0 * torch.rand(1, *size, generator=gen)
        mask[key] = torch.ones(1, *size)
        scale[key] = 0.2 + torch.rand(1, *size, generator=gen)
        outputs[key] = {"depth": gt[key] + torch.randn(1, *size, generator=gen)}
        refined.append(gt[key] + 0.5 * torch.randn(1, *size, generator=gen))
    return gt, mask, scale, outputs, refined


def test_multistage_scale_ms_scales_every_term():
    gt, mask, scale, outputs, refined = _stages()
    alpha, beta_k = (0.5, 1.0, 2.0), (3.0, 1.5)
    loss = MultiStageDepthLoss(dlossw=alpha, refined_weights=beta_k)
    for index in range(2):  # stage dicts that hold their refined depth
        outputs[f"stage{index + 1}"]["refined_depth"] = refined[index]
    total, last = loss(outputs, gt, mask, scale_ms=scale)
    expected = 0.0
    for index, key in enumerate(gt):
        expected += alpha[index] * _naive(outputs[key]["depth"], gt[key], mask[key], 1.0, scale[key])
        if index < 2:
            expected += beta_k[index] * _naive(refined[index], gt[key], mask[key], 1.0, scale[key])
    assert float(total) == pytest.approx(expected, rel=1e-5)
    assert float(last) == pytest.approx(
        _naive(outputs["stage3"]["depth"], gt["stage3"], mask["stage3"], 1.0, scale["stage3"]), rel=1e-5
    )
    unscaled, _ = loss(outputs, gt, mask)
    ones = {k: torch.ones_like(v) for k, v in scale.items()}
    torch.testing.assert_close(loss(outputs, gt, mask, scale_ms=ones)[0], unscaled)
    torch.testing.assert_close(loss(outputs, gt, mask, scale_ms=None)[0], unscaled)


def test_multistage_scale_ms_is_checked():
    gt, mask, scale, outputs, _ = _stages()
    loss = MultiStageDepthLoss()
    with pytest.raises(KeyError, match="`scale_ms` has no entry 'stage3'"):
        loss(outputs, gt, mask, scale_ms={k: scale[k] for k in ("stage1", "stage2")})
    with pytest.raises(TypeError, match="`scale_ms` must be None or a per-stage dict"):
        loss(outputs, gt, mask, scale_ms=[scale["stage1"]])
