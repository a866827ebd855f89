"""The training variance volume (VarianceCostFunction): gradients by gradcheck and against the naive
out-of-place formula, less saved memory than the autograd graph, and its layouts and dtypes."""

import math

import pytest
import torch

from mvsblocks.cost import cost_volume, variance_aggregation
from mvsblocks.cost.variance_function import VarianceCostFunction, variance_cost_volume_autograd
from mvsblocks.cost.volume import PreparedCostVolume, prepare_cost_volume
from mvsblocks.geometry import homography_warp
from mvsblocks.geometry.homography import sample_source_view
from mvsblocks.geometry.homography_grid import homography_grid, relative_projection
from tests._helpers import intrinsics, proj, rotation_y, translation

H, W = 5, 6


def _rig(B=1, dtype=torch.float64):
    """Three views: the reference, a wide baseline (samples outside the image), a source turned by 80
    degrees (points behind it)."""
    K = intrinsics(6.0, (W - 1) / 2, (H - 1) / 2)
    extrinsics = [translation(), translation(-0.6), rotation_y(math.radians(80)) @ translation(-0.3)]
    P = torch.stack([proj(K, E) for E in extrinsics])
    return P.to(dtype).expand(B, 3, 4, 4).clone()


def _hypotheses(kind, B=1, dtype=torch.float64):
    planes = torch.tensor([0.8, 1.5, 3.0], dtype=dtype).expand(B, 3)
    if kind == "planes":
        return planes.contiguous()
    torch.manual_seed(1)
    return planes[..., None, None] + 0.2 * torch.rand(B, 1, H, W, dtype=dtype)


def _grids(P, hypotheses):
    return [homography_grid(relative_projection(P[:, v], P[:, 0]), hypotheses, (H, W), (H, W)) for v in (1, 2)]


def test_the_rig_samples_outside_the_image_and_behind_a_camera():
    (grid1, front1), (_, front2) = _grids(_rig(), _hypotheses("per_pixel"))
    assert front1.all() and (grid1.abs() > 1).any(-1).any()  # in front, partly outside the image
    assert not front2.all() and front2.any()  # partly behind the turned source


def _naive(features, P, hypotheses):
    """The textbook formula: every view's volume materialised, the population variance of the stack."""
    D = hypotheses.shape[1]
    volumes = [features[:, 0].unsqueeze(2).expand(-1, -1, D, -1, -1)]
    volumes += [homography_warp(features[:, v], P[:, v], P[:, 0], hypotheses) for v in range(1, features.shape[1])]
    return torch.stack(volumes).var(dim=0, unbiased=False)


@pytest.mark.parametrize("kind", ["planes", "per_pixel"])
@pytest.mark.parametrize("B", [1, 2])
def test_gradcheck_of_the_function(kind, B):
    P, hyp = _rig(B), _hypotheses(kind, B)
    grids = [grid for grid, _ in _grids(P, hyp)]
    torch.manual_seed(0)
    ref = torch.rand(B, 2, H, W, dtype=torch.float64, requires_grad=True)
    sources = [torch.rand(B, 2, H, W, dtype=torch.float64, requires_grad=True) for _ in range(2)]
    assert torch.autograd.gradcheck(
        lambda r, s1, s2: variance_cost_volume_autograd(r, [s1, s2], grids), (ref, *sources)
    )


@pytest.mark.parametrize("kind", ["planes", "per_pixel"])
def test_gradcheck_of_the_training_cost_volume(kind):
    P, hyp = _rig(1), _hypotheses(kind, 1)
    torch.manual_seed(0)
    features = torch.rand(1, 3, 2, H, W, dtype=torch.float64, requires_grad=True)
    assert cost_volume(features, P, hyp).grad_fn.name() == "VarianceCostFunctionBackward"
    assert torch.autograd.gradcheck(lambda f: cost_volume(f, P, hyp), (features,))


@pytest.mark.parametrize("kind", ["planes", "per_pixel"])
def test_values_and_feature_gradients_equal_the_naive_formula(kind):
    P, hyp = _rig(2, torch.float32), _hypotheses(kind, 2, torch.float32)
    torch.manual_seed(0)
    features = torch.rand(2, 3, 4, H, W)
    upstream = torch.randn(2, 4, 3, H, W)
    results = []
    for build in (cost_volume, _naive):
        f = features.clone().requires_grad_()
        volume = build(f, P, hyp)
        (volume * upstream).sum().backward()
        results.append((volume.detach(), f.grad))
    (volume, grad), (expected, expected_grad) = results
    assert ((volume - expected).abs().max() / expected.abs().max()) <= 1e-5
    assert ((grad - expected_grad).abs().max() / expected_grad.abs().max()) <= 1e-5


def test_clamped_samples_get_no_gradient():
    """Where rounding makes ``Σx²/V - mean²`` negative the volume is clamped to 0, and so is its gradient
    (the samples there still differ from their mean), exactly as autograd's clamp does."""
    size = 5  # (size - 1) / 2 = 2: the identity grid below samples pixel centres exactly
    axis = torch.arange(size, dtype=torch.float32) / 2 - 1
    identity = torch.stack(torch.meshgrid(axis, axis, indexing="xy"), dim=-1)[None, None]  # (1, 1, 5, 5, 2)
    torch.manual_seed(0)
    views = [1e4 + 1e-3 * torch.randint(0, 4, (1, 8, size, size)).float() for _ in range(3)]
    raw = torch.stack(views).square().mean(0) - torch.stack(views).mean(0).square()
    clamped = raw < 0
    assert (clamped & (torch.stack(views) != torch.stack(views).mean(0)).any(0)).any()  # yet not all equal
    upstream = clamped[:, :, None].float()
    grads = []
    for build in ("function", "autograd"):
        ref, s1, s2 = (view.clone().requires_grad_() for view in views)
        if build == "function":
            volume = variance_cost_volume_autograd(ref, [s1, s2], [identity, identity])
        else:
            warped = (sample_source_view(source, identity) for source in (s1, s2))
            volume = variance_aggregation(ref[:, :, None], warped, 3)
        (volume * upstream).sum().backward()
        grads.append(torch.cat([ref.grad, s1.grad, s2.grad]))
    assert torch.equal(grads[0], torch.zeros_like(grads[0])) and torch.equal(grads[1], grads[0])


def test_training_volumes_equal_the_out_of_place_formula_bitwise():
    P, hyp = _rig(2, torch.float32), _hypotheses("per_pixel", 2, torch.float32)
    features = torch.rand(2, 3, 4, H, W, requires_grad=True)
    prepared = prepare_cost_volume(features, P)
    warped = (sample_source_view(features[:, v], grid) for v, grid in enumerate(prepared.grids(hyp), 1))
    expected = variance_aggregation(features[:, 0, :, None], warped, 3)
    assert torch.equal(prepared.build(hyp), expected)


def _saved_bytes(fn):
    saved = [0]

    def pack(tensor):
        saved[0] += tensor.numel() * tensor.element_size()
        return tensor

    with torch.autograd.graph.saved_tensors_hooks(pack, lambda tensor: tensor):
        fn().sum().backward()
    return saved[0]


def test_it_saves_less_than_the_out_of_place_graph():
    torch.manual_seed(0)
    features = torch.rand(1, 3, 16, 24, 32, requires_grad=True)
    K = intrinsics(30.0, 15.5, 11.5)
    P = torch.stack([proj(K, translation(-0.1 * v)) for v in range(3)]).float()[None]
    hyp = 2.0 + torch.rand(1, 8, 24, 32)
    prepared = prepare_cost_volume(features, P)

    def out_of_place():
        warped = (sample_source_view(features[:, v], grid) for v, grid in enumerate(prepared.grids(hyp), 1))
        return variance_aggregation(prepared.ref, warped, 3)

    function, graph = _saved_bytes(lambda: prepared.build(hyp)), _saved_bytes(out_of_place)
    volume = 16 * 8 * 24 * 32 * 4
    # the mean, a one-byte mask, the grids (2 of 16 channels per source) and the features: 1.875 volumes
    assert function <= 1.9 * volume
    assert graph >= 2 * function  # the graph keeps every warped volume, the sums and their squares


def test_only_the_views_that_need_a_gradient_get_one():
    P, hyp = _rig(1, torch.float32), _hypotheses("planes", 1, torch.float32)
    grids = [grid for grid, _ in _grids(P, hyp)]
    ref, s1, s2 = (torch.rand(1, 2, H, W) for _ in range(3))
    s1.requires_grad_()
    VarianceCostFunction.apply((True, torch.contiguous_format), ref, s1, s2, *grids).sum().backward()
    assert s1.grad is not None and ref.grad is None and s2.grad is None


@pytest.mark.parametrize("grad", [False, True])
@pytest.mark.parametrize("aggregation", ["variance", "groupwise_correlation"])
def test_build_writes_the_requested_layout(grad, aggregation):
    P, hyp = _rig(2, torch.float32), _hypotheses("per_pixel", 2, torch.float32)
    features = torch.rand(2, 3, 4, H, W).requires_grad_(grad)
    groups = 2 if aggregation != "variance" else None
    with torch.set_grad_enabled(grad):
        prepared: PreparedCostVolume = prepare_cost_volume(features, P, aggregation, groups)
        plain = prepared.build(hyp)
        channels_last = prepared.build(hyp, memory_format=torch.channels_last_3d)
    assert channels_last.is_contiguous(memory_format=torch.channels_last_3d)
    assert torch.equal(channels_last, plain) and channels_last.requires_grad == grad
    if grad:
        (features_grad,) = torch.autograd.grad(channels_last.sum(), features)
        assert torch.allclose(features_grad, torch.autograd.grad(plain.sum(), features)[0], atol=1e-6)


def test_half_precision_features_give_a_float32_volume_and_gradients_in_their_dtype():
    P, hyp = _rig(1, torch.float32), _hypotheses("per_pixel", 1, torch.float32)
    features = torch.rand(1, 3, 4, H, W).bfloat16().requires_grad_()
    volume = cost_volume(features, P, hyp)
    assert volume.dtype == torch.float32
    volume.sum().backward()
    assert features.grad.dtype == torch.bfloat16
    reference = features.detach().float().requires_grad_()
    cost_volume(reference, P, hyp).sum().backward()
    assert torch.allclose(features.grad.float(), reference.grad, rtol=1e-2, atol=1e-2)


def test_the_warp_recomputed_in_backward_is_the_forward_one():
    P, hyp = _rig(1, torch.float32), _hypotheses("per_pixel", 1, torch.float32)
    src = torch.rand(1, 2, H, W)
    grid, _ = homography_grid(relative_projection(P[:, 1], P[:, 0]), hyp, (H, W), (H, W))
    assert torch.equal(sample_source_view(src, grid), homography_warp(src, P[:, 1], P[:, 0], hyp))
