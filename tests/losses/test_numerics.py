"""Loss numerics: float32-or-better reductions, invalid ground truth, degenerate clamp ranges.

The oracles are naive float64 formulas evaluated on the very values (cast to float64) that the loss
received, so the only error allowed is the float32 accumulation.
"""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from mvsblocks.losses import (
    ClampRefinedDepthLoss,
    MultiStageDepthLoss,
    cas_mvsnet_loss,
    clamp_refined_depth,
    masked_smooth_l1,
    valid_depth_mask,
)

DTYPES = [torch.float16, torch.bfloat16, torch.float32, torch.float64]
SIZES = [(2, 256, 256), (1, 384, 512)]
NAN, INF = float("nan"), float("inf")


def _rel(dtype):
    return 1e-12 if dtype == torch.float64 else 2e-5


def _naive_smooth_l1(estimate, target, mask, beta=1.0):
    """Smooth-L1 mean in float64 numpy over mask & finite & positive GT, one formula per pixel."""
    e, t = estimate.detach().double().numpy(), target.double().numpy()
    m = (mask.double().numpy() > 0.5) & np.isfinite(t) & (t > 0)
    d = np.abs(e[m] - t[m])
    per = np.where(d < beta, 0.5 * d**2 / beta, d - 0.5 * beta) if beta > 0 else d
    return float(per.sum() / max(m.sum(), 1))


def _depths(shape, dtype, seed=0, spread=5.0, centre=600.0):
    g = torch.Generator().manual_seed(seed)
    estimate = (centre + spread * torch.randn(shape, generator=g, dtype=torch.float64)).to(dtype)
    target = (centre + spread * torch.randn(shape, generator=g, dtype=torch.float64)).to(dtype)
    mask = torch.rand(shape, generator=g) > 0.3
    return estimate, target, mask


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("shape", SIZES)
def test_masked_smooth_l1_matches_float64_reference(dtype, shape):
    estimate, target, mask = _depths(shape, dtype)
    loss = masked_smooth_l1(estimate, target, mask.float())
    assert loss.dtype == (torch.float64 if dtype == torch.float64 else torch.float32)
    assert loss.item() == pytest.approx(_naive_smooth_l1(estimate, target, mask), rel=_rel(dtype))


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
def test_masked_smooth_l1_half_small_terms_and_gradient(dtype):
    estimate, target, mask = _depths((2, 256, 256), dtype, spread=0.01, centre=1.0)  # tiny terms (metres)
    estimate.requires_grad_()
    loss = masked_smooth_l1(estimate, target, mask)
    assert loss.item() == pytest.approx(_naive_smooth_l1(estimate, target, mask), rel=2e-5)
    loss.backward()
    assert estimate.grad.dtype == dtype and torch.isfinite(estimate.grad).all()
    e64 = estimate.detach().double().requires_grad_()
    masked_smooth_l1(e64, target.double(), mask).backward()
    # float16 gradients of a mean over 1e5 pixels are subnormal: allow its last step, 2**-24
    assert torch.allclose(estimate.grad.double(), e64.grad, rtol=1e-2, atol=2**-24)


def test_masked_smooth_l1_mixed_dtypes_promote():
    estimate, target, mask = _depths((1, 64, 64), torch.float16)
    assert masked_smooth_l1(estimate, target.double(), mask).dtype == torch.float64
    assert masked_smooth_l1(estimate, target.bfloat16(), mask).dtype == torch.float32


@pytest.mark.parametrize("bad", [NAN, INF, -INF, 0.0, -3.0])
def test_invalid_gt_inside_the_mask_is_left_out(bad):
    estimate, target, mask = _depths((2, 32, 32), torch.float32)
    estimate.requires_grad_()
    poisoned = target.clone()
    poisoned[0, :5] = bad
    inside = mask.clone()
    inside[0, :5] = True
    loss = masked_smooth_l1(estimate, poisoned, inside)
    cut = inside.clone()
    cut[0, :5] = False
    assert torch.isfinite(loss)
    assert torch.allclose(loss, F.smooth_l1_loss(estimate[cut], target[cut]))
    loss.backward()
    assert torch.isfinite(estimate.grad).all() and estimate.grad[0, :5].abs().sum() == 0


@pytest.mark.parametrize("dtype", DTYPES)
def test_all_invalid_gt_gives_zero_with_a_graph(dtype):
    estimate = torch.full((1, 8, 8), 600.0, dtype=dtype, requires_grad=True)
    target = torch.full((1, 8, 8), NAN, dtype=dtype)
    target[0, 0] = -1.0
    loss = masked_smooth_l1(estimate, target, torch.ones(1, 8, 8))
    assert loss.item() == 0.0 and loss.requires_grad
    loss.backward()
    assert torch.isfinite(estimate.grad).all()


def test_valid_depth_mask():
    gt = torch.tensor([[1.0, NAN, INF, -INF, 0.0, -1.0, 2.0]])
    assert valid_depth_mask(gt, torch.ones(1, 7)).tolist() == [[True] + [False] * 5 + [True]]
    mask = torch.tensor([[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, NAN]])
    assert valid_depth_mask(gt, mask).tolist() == [[True] + [False] * 6]
    with pytest.raises(ValueError, match="`mask` must have the shape"):
        valid_depth_mask(gt, torch.ones(7))


# ------------------------------------------------------------------------------- clamp-refined depth
def _volume(shape, D=48, seed=0):
    """Hypotheses on multiples of 8 and bounds on multiples of 4 (exact in bfloat16), so the official
    two-step clamp is exact in every dtype and equals ``np.clip``."""
    g = torch.Generator().manual_seed(seed)
    B, H, W = shape
    probability = torch.softmax(3 * torch.randn(B, D, H, W, generator=g, dtype=torch.float64), 1)
    hypotheses = (424.0 + 8 * torch.arange(D, dtype=torch.float64)).view(1, D, 1, 1).expand(B, D, H, W)
    centre = 4 * torch.randint(115, 200, (B, H, W), generator=g).double()
    half = 4 * torch.randint(1, 25, (B, H, W), generator=g).double()
    return probability, hypotheses, centre - half, centre + half


def _naive_refined(probability, hypotheses, lo, hi, eps=1e-10):
    p, L = probability.double().numpy(), hypotheses.double().numpy()
    lo, hi = lo.double().numpy()[:, None], hi.double().numpy()[:, None]
    clamped = np.clip(L, lo, hi)
    kept = np.where(clamped != L, 0.0, p) + eps
    return (kept * clamped).sum(1) / kept.sum(1)


@pytest.mark.parametrize("dtype", DTYPES)
def test_clamp_refined_depth_matches_float64_reference(dtype):
    volume = [t.to(dtype) for t in _volume((1, 256, 256))]
    refined = clamp_refined_depth(*volume)
    assert refined.dtype == (torch.float64 if dtype == torch.float64 else torch.float32)
    expected = torch.from_numpy(_naive_refined(*volume))
    assert torch.allclose(refined.double(), expected, rtol=_rel(dtype), atol=0)


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
def test_half_volume_fully_cut_off_stays_finite(dtype):
    """eps = 1e-10 underflows in float16; the renormalisation must not divide 0 by 0."""
    probability = torch.zeros(1, 8, 4, 4, dtype=dtype)
    probability[:, 0] = 1.0  # all mass at 1, outside [4, 6]
    hyp = torch.linspace(1, 8, 8, dtype=dtype).expand(1, 8)
    refined = clamp_refined_depth(probability, hyp, torch.full((1, 4, 4), 4.0), torch.full((1, 4, 4), 6.0))
    assert torch.isfinite(refined).all()
    assert torch.allclose(refined, hyp.float().clamp(4, 6).mean().expand(1, 4, 4))


@pytest.mark.parametrize("soft", [None, 0.5])
def test_zero_mass_with_zero_eps_gives_mean_of_clamped_hypotheses(soft):
    probability = torch.zeros(1, 8, 2, 2, dtype=torch.float64)
    hyp = torch.linspace(1, 8, 8, dtype=torch.float64).expand(1, 8)
    lo, hi = torch.full((1, 2, 2), 2.5, dtype=torch.float64), torch.full((1, 2, 2), 6.5, dtype=torch.float64)
    refined = clamp_refined_depth(probability, hyp, lo, hi, eps=0.0, soft_temperature=soft)
    assert torch.allclose(refined, hyp.clamp(2.5, 6.5).mean().expand(1, 2, 2))


def test_degenerate_range_gives_its_single_depth():
    p = torch.softmax(torch.randn(1, 8, 3, 3, dtype=torch.float64), 1)
    hyp = torch.linspace(1, 8, 8, dtype=torch.float64).expand(1, 8)
    for value in (4.0, 4.3):  # on a hypothesis and between two
        bound = torch.full((1, 3, 3), value, dtype=torch.float64)
        assert torch.allclose(clamp_refined_depth(p, hyp, bound, bound), bound)
        soft = clamp_refined_depth(p, hyp, bound, bound, soft_temperature=0.5)
        assert torch.isfinite(soft).all() and torch.allclose(soft, bound)


@pytest.mark.parametrize("D", [1, 4])
def test_soft_window_on_zero_spacing_is_the_hard_clamp_with_finite_gradient(D):
    """All hypotheses equal: the window has no width; before, τ = tiny gave gradients of ~1e30."""
    p = torch.softmax(torch.randn(1, D, 2, 2, dtype=torch.float64), 1)
    hyp = torch.full((1, D), 5.0, dtype=torch.float64)
    lo = torch.tensor([[[4.0, 5.0], [5.5, 3.0]]], dtype=torch.float64, requires_grad=True)
    hi = (lo.detach() + 1).requires_grad_()
    soft = clamp_refined_depth(p, hyp, lo, hi, soft_temperature=0.5)
    assert torch.allclose(soft, clamp_refined_depth(p, hyp, lo, hi))
    gt = torch.full((1, 2, 2), 5.2, dtype=torch.float64)
    ClampRefinedDepthLoss(soft_temperature=0.5)(p, hyp, lo, hi, gt, torch.ones(1, 2, 2)).backward()
    assert lo.grad.abs().max() <= 1.0 and hi.grad.abs().max() <= 1.0


def test_an_inverted_range_gives_lo_as_the_official_clamp_does():
    p = torch.softmax(torch.randn(1, 8, 2, 2), 1)
    lo, hi = torch.full((1, 2, 2), 5.0), torch.full((1, 2, 2), 6.0)
    lo[0, 1, 1] = 7.0
    refined = clamp_refined_depth(p, torch.linspace(1, 8, 8).expand(1, 8), lo, hi)
    assert torch.isfinite(refined).all()
    assert refined[0, 1, 1] == pytest.approx(7.0)


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16, torch.float32])
def test_clamp_refined_loss_half_matches_reference_and_gradients_flow(dtype):
    probability, hyp, lo, hi = (t.to(dtype) for t in _volume((1, 256, 256)))
    g = torch.Generator().manual_seed(3)
    gt = (500 + 350 * torch.rand(1, 256, 256, generator=g, dtype=torch.float64)).to(dtype)
    mask = torch.rand(1, 256, 256, generator=g) > 0.5
    lo, hi = lo.requires_grad_(), hi.requires_grad_()
    loss = ClampRefinedDepthLoss(soft_temperature=0.5)(probability, hyp, lo, hi, gt, mask)
    refined64 = clamp_refined_depth(probability.double(), hyp.double(), lo.double(), hi.double(), soft_temperature=0.5)
    assert loss.item() == pytest.approx(_naive_smooth_l1(refined64, gt, mask), rel=1e-4)
    loss.backward()
    assert lo.grad.dtype == dtype and torch.isfinite(lo.grad).all() and torch.isfinite(hi.grad).all()
    assert lo.grad.abs().sum() > 0


def test_nan_gt_inside_the_mask_does_not_poison_the_refined_loss_gradient():
    probability, hyp, lo, hi = _volume((1, 16, 16), D=8)
    lo, hi = lo.requires_grad_(), hi.requires_grad_()
    gt = torch.full((1, 16, 16), 600.0, dtype=torch.float64)
    gt[0, :4] = NAN
    loss = ClampRefinedDepthLoss(soft_temperature=0.5)(probability, hyp, lo, hi, gt, torch.ones(1, 16, 16))
    loss.backward()
    assert torch.isfinite(loss) and torch.isfinite(lo.grad).all() and lo.grad[0, :4].abs().sum() == 0


# ----------------------------------------------------------------------------------- multi-stage total
@pytest.mark.parametrize("dtype", DTYPES)
def test_multistage_total_matches_float64_reference(dtype):
    sizes = {"stage1": (64, 80), "stage2": (128, 160), "stage3": (256, 320)}
    outputs, gt, mask, expected = {}, {}, {}, 0.0
    for i, (key, (h, w)) in enumerate(sizes.items()):
        est, target, m = _depths((2, h, w), dtype, seed=i)
        target[0, 0, :7] = NAN  # invalid GT inside the mask is left out
        m[0, 0, :7] = True
        outputs[key], gt[key], mask[key] = {"depth": est.requires_grad_()}, target, m.float()
        expected += (0.5, 1.0, 2.0)[i] * _naive_smooth_l1(est, target, m)
    total, last = cas_mvsnet_loss(outputs, gt, mask, dlossw=[0.5, 1.0, 2.0])
    assert total.dtype == (torch.float64 if dtype == torch.float64 else torch.float32)
    assert total.item() == pytest.approx(expected, rel=_rel(dtype))
    assert last.item() == pytest.approx(_naive_smooth_l1(outputs["stage3"]["depth"], gt["stage3"], mask["stage3"]))
    total.backward()
    assert all(torch.isfinite(o["depth"].grad).all() for o in outputs.values())


def test_multistage_with_all_invalid_stage_is_finite():
    outputs = {f"stage{i}": {"depth": torch.full((1, 4, 4), 600.0, requires_grad=True)} for i in (1, 2, 3)}
    gt = {k: torch.full((1, 4, 4), 590.0) for k in outputs}
    gt["stage2"] = torch.full((1, 4, 4), NAN)
    mask = {k: torch.ones(1, 4, 4) for k in outputs}
    total, _ = MultiStageDepthLoss()(outputs, gt, mask)
    assert total.item() == pytest.approx((0.5 + 2.0) * 9.5)
    total.backward()
    assert torch.isfinite(outputs["stage2"]["depth"].grad).all()
