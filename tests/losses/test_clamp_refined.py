import pytest
import torch
import torch.nn.functional as F

from mvsblocks import ClampRefinedDepthLoss, clamp_refined_depth, soft_argmin

L = torch.linspace(400.0, 800.0, 41, dtype=torch.float64).view(1, 41, 1, 1)


def _gaussian(mu: float, sigma: float) -> torch.Tensor:
    p = torch.exp(-0.5 * ((L - mu) / sigma) ** 2)
    return p / p.sum(1, keepdim=True)


def _bounds(lo: float, hi: float):
    return torch.full((1, 1, 1), lo, dtype=torch.float64), torch.full((1, 1, 1), hi, dtype=torch.float64)


@pytest.mark.parametrize("mode", ["one_hot", "gaussian"])
def test_covering_range_equals_soft_argmin(mode):
    if mode == "one_hot":
        p = torch.zeros_like(L)
        p[:, 17] = 1.0
    else:
        p = _gaussian(610.0, 25.0)
    refined = clamp_refined_depth(p, L, *_bounds(350.0, 850.0))
    assert torch.allclose(refined, soft_argmin(p, L), atol=1e-8)


def test_one_hot_cut_off_falls_back_to_mean_of_clamped_hypotheses():
    p = torch.zeros_like(L)
    p[:, 5] = 1.0  # 450 mm, outside [600, 700]
    refined = clamp_refined_depth(p, L, *_bounds(600.0, 700.0))
    # only eps-mass remains, spread uniformly: the refined depth is the mean of the clamped hypotheses
    assert torch.allclose(refined, L.clamp(600.0, 700.0).mean(1))


def test_gaussian_cut_off_is_the_truncated_mean():
    p = _gaussian(610.0, 30.0)
    refined = clamp_refined_depth(p, L, *_bounds(600.0, 700.0), eps=0.0)
    kept = ((L >= 600) & (L <= 700)).double()
    expected = (p * kept * L).sum(1) / (p * kept).sum(1)
    assert torch.allclose(refined, expected)
    assert refined > soft_argmin(p, L)


def test_ground_truth_outside_the_range_gives_a_larger_loss():
    p = _gaussian(610.0, 15.0)
    gt, mask = torch.full((1, 1, 1), 610.0, dtype=torch.float64), torch.ones(1, 1, 1)
    loss = ClampRefinedDepthLoss()
    covering = loss(p, L, *_bounds(550.0, 700.0), gt, mask)
    missing = loss(p, L, *_bounds(640.0, 760.0), gt, mask)
    assert missing > covering + 10.0


def test_loss_is_masked_smooth_l1():
    p = torch.softmax(torch.randn(2, 8, 3, 4, dtype=torch.float64), 1)
    hyp = torch.linspace(1, 8, 8, dtype=torch.float64).view(1, 8, 1, 1).expand(2, 8, 3, 4)
    lo, hi = torch.full((2, 3, 4), 2.5, dtype=torch.float64), torch.full((2, 3, 4), 6.5, dtype=torch.float64)
    gt = 1 + 7 * torch.rand(2, 3, 4, dtype=torch.float64)
    mask = torch.rand(2, 3, 4) > 0.4
    refined = clamp_refined_depth(p, hyp, lo, hi)
    expected = F.smooth_l1_loss(refined[mask], gt[mask])
    assert torch.allclose(ClampRefinedDepthLoss()(p, hyp, lo, hi, gt, mask.float()), expected)


def test_empty_mask_gives_zero_with_graph():
    p = torch.softmax(torch.randn(1, 8, 3, 4), 1)
    lo = torch.full((1, 3, 4), 2.0, requires_grad=True)
    hi = torch.full((1, 3, 4), 6.0, requires_grad=True)
    loss = ClampRefinedDepthLoss(soft_temperature=0.5)(
        p, torch.linspace(1, 8, 8).expand(1, 8), lo, hi, torch.full((1, 3, 4), float("nan")), torch.zeros(1, 3, 4)
    )
    assert loss.item() == 0.0 and loss.requires_grad
    loss.backward()
    assert torch.isfinite(lo.grad).all()


def test_soft_window_passes_real_gradient_to_bounds():
    p = _gaussian(610.0, 20.0).float()
    hyp = L.float()
    gt, mask = torch.full((1, 1, 1), 610.0), torch.ones(1, 1, 1)
    grads = {}
    for name, temperature in (("hard", None), ("soft", 0.5)):
        lo = torch.full((1, 1, 1), 615.0, requires_grad=True)  # cuts the lower half of the mass off
        hi = torch.full((1, 1, 1), 700.0, requires_grad=True)
        ClampRefinedDepthLoss(soft_temperature=temperature)(p, hyp, lo, hi, gt, mask).backward()
        grads[name] = lo.grad.abs().item()
    assert grads["hard"] < 1e-6
    assert grads["soft"] > 1e-2
    assert grads["soft"] > 1e4 * max(grads["hard"], 1e-12)


def test_soft_window_converges_to_hard_clamp():
    p = _gaussian(610.0, 20.0)
    hard = clamp_refined_depth(p, L, *_bounds(605.0, 705.0))
    soft = clamp_refined_depth(p, L, *_bounds(605.0, 705.0), soft_temperature=1e-3)
    assert torch.allclose(hard, soft, atol=1e-6)


def test_gradcheck_soft_bounds():
    p = torch.softmax(torch.randn(1, 6, 2, 2, dtype=torch.float64), 1)
    hyp = torch.linspace(1, 6, 6, dtype=torch.float64).view(1, 6, 1, 1).expand(1, 6, 2, 2)
    lo = torch.full((1, 2, 2), 2.3, dtype=torch.float64, requires_grad=True)
    hi = torch.full((1, 2, 2), 4.6, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: clamp_refined_depth(p, hyp, a, b, soft_temperature=0.7), (lo, hi))


def test_errors():
    with pytest.raises(ValueError, match=r"`lo` must have shape \(B, H, W\)=\(1, 3, 4\)"):
        clamp_refined_depth(torch.rand(1, 4, 3, 4), torch.rand(1, 4), torch.rand(1, 3, 3), torch.rand(1, 3, 4))
    with pytest.raises(ValueError, match="`hypotheses` has D=5"):
        clamp_refined_depth(torch.rand(1, 4, 3, 4), torch.rand(1, 5), torch.rand(1, 3, 4), torch.rand(1, 3, 4))
