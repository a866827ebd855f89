import pytest
import torch

from mvsblocks import CostVolume, cost_volume
from mvsblocks.geometry import Cameras, homography_warp
from mvsblocks.nn import ConvNormAct3d
from tests._helpers import intrinsics, proj, rotation_y, translation


def _rig(B=1, V=3, H=8, W=16, dtype=torch.float32):
    K = intrinsics(20.0, (W - 1) / 2, (H - 1) / 2)
    P = torch.stack([proj(K, rotation_y(0.05 * v) @ translation(-0.2 * v)) for v in range(V)])
    return P.to(dtype).expand(B, V, 4, 4).clone()


def _naive_variance(features, P, hyp):
    """The textbook definition: materialise every view's volume and take the population variance."""
    D = hyp.shape[1]
    volumes = [features[:, 0].unsqueeze(2).repeat(1, 1, D, 1, 1)]
    for v in range(1, features.shape[1]):
        volumes.append(homography_warp(features[:, v], P[:, v], P[:, 0], hyp))
    return torch.stack(volumes).var(dim=0, unbiased=False)


def _naive_groupwise(features, P, hyp, G):
    B, V, C, H, W = features.shape
    ref = features[:, 0].unsqueeze(2)
    corr = 0
    for v in range(1, V):
        warped = homography_warp(features[:, v], P[:, v], P[:, 0], hyp)
        corr = corr + (warped * ref).view(B, G, C // G, -1, H, W).mean(2)
    return corr / (V - 1)


@pytest.mark.parametrize("V", [2, 3, 5])
@pytest.mark.parametrize("grad", [False, True])
def test_variance_matches_naive(V, grad):
    features = torch.rand(2, V, 4, 8, 16, dtype=torch.float64).requires_grad_(grad)
    P = _rig(2, V, dtype=torch.float64)
    hyp = torch.tensor([[2.0, 3.0, 5.0], [1.5, 2.5, 4.0]], dtype=torch.float64)
    expected = _naive_variance(features.detach(), P, hyp)
    with torch.set_grad_enabled(grad):
        out = cost_volume(features, P, hyp, depth_chunk=2)
    assert out.shape == (2, 4, 3, 8, 16) and out.requires_grad == grad  # in training: VarianceCostFunction
    assert torch.allclose(out.detach(), expected, atol=1e-12)


def test_per_pixel_hypotheses_and_chunks_agree():
    features = torch.rand(1, 3, 4, 8, 16)
    P = _rig()
    hyp = 2.0 + torch.rand(1, 8, 8, 16)
    with torch.no_grad():
        full = cost_volume(features, P, hyp, depth_chunk=8)
        chunked = cost_volume(features, P, hyp, depth_chunk=3)
    assert torch.equal(full, chunked)
    assert torch.allclose(full, _naive_variance(features, P, hyp), atol=1e-6)


def test_variance_is_never_negative():
    # identical views: the exact variance is 0 and rounding must not make it negative
    features = (1000.0 + torch.rand(1, 1, 4, 8, 16)).expand(1, 4, 4, 8, 16)
    P = _rig(V=1).expand(1, 4, 4, 4)
    with torch.no_grad():
        out = cost_volume(features, P, torch.tensor([[1.0, 2.0]]))
    assert (out >= 0).all()


@pytest.mark.parametrize("grad", [False, True])
def test_groupwise_correlation_matches_naive(grad):
    features = torch.rand(1, 4, 8, 8, 16, dtype=torch.float64)
    P = _rig(V=4, dtype=torch.float64)
    hyp = torch.tensor([[2.0, 3.0]], dtype=torch.float64)
    with torch.set_grad_enabled(grad):
        out = cost_volume(features, P, hyp, aggregation="groupwise_correlation", groups=4)
    assert out.shape == (1, 4, 2, 8, 16)
    assert torch.allclose(out, _naive_groupwise(features, P, hyp, 4), atol=1e-12)


def test_inference_does_not_modify_inputs():
    features = torch.rand(1, 3, 4, 8, 16)
    copy = features.clone()
    with torch.no_grad():
        cost_volume(features, _rig(), torch.tensor([[2.0, 3.0]]))
    assert torch.equal(features, copy)


def test_gradcheck_variance_and_groupwise():
    features = torch.rand(1, 3, 4, 4, 6, dtype=torch.float64, requires_grad=True)
    P = _rig(V=3, H=4, W=6, dtype=torch.float64)
    hyp = torch.tensor([[2.0, 3.0]], dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda f: cost_volume(f, P, hyp), (features,))
    assert torch.autograd.gradcheck(
        lambda f: cost_volume(f, P, hyp, aggregation="groupwise_correlation", groups=2), (features,)
    )


def test_module_form():
    cv = CostVolume("groupwise_correlation", groups=2)
    assert cv.out_channels(8) == 2
    out = cv(torch.rand(1, 2, 4, 8, 16), _rig(V=2), torch.tensor([[2.0]]))
    assert out.shape == (1, 2, 1, 8, 16)


@pytest.mark.parametrize("aggregation", ["variance", "groupwise_correlation", "visible_variance"])
@pytest.mark.parametrize("grad", [False, True])
def test_cameras_give_the_numbers_of_the_projection_matrices(aggregation, grad):
    """Oracle: the raw ``(B, V, 4, 4)`` form. ``Cameras`` at the features' resolution give the same bits."""
    K = intrinsics(20.0, 7.5, 3.5).float().expand(2, 3, 3, 3)
    E = torch.stack([rotation_y(0.05 * v) @ translation(-0.2 * v) for v in range(3)]).float().expand(2, 3, 4, 4)
    cams = Cameras(K, E)
    features = torch.rand(2, 3, 4, 8, 16, requires_grad=grad)
    hyp = torch.tensor([[1.5, 2.0, 4.0]]).expand(2, 3)
    groups = 2 if aggregation == "groupwise_correlation" else None
    raw = cost_volume(features, cams.projection_matrices(), hyp, aggregation, groups)
    assert torch.equal(cost_volume(features, cams, hyp, aggregation, groups), raw)
    module = CostVolume(aggregation, groups)
    assert torch.equal(module(features, cams, hyp), raw)
    with torch.no_grad():
        block = ConvNormAct3d(module.out_channels(4), 4).eval()
        streamed = module.stream_first_block(features, cams, hyp, block)
        assert torch.allclose(streamed, block(raw), atol=1e-5)
    with pytest.raises(ValueError, match="`proj` has V=3"):
        cost_volume(features[:, :2], cams, hyp)


@pytest.mark.parametrize("aggregation", ["variance", "visible_variance", "view_weighted_variance"])
def test_groups_are_refused_where_they_do_not_apply(aggregation):
    with pytest.raises(ValueError, match=r"`groups` applies to aggregation='groupwise_correlation' only"):
        CostVolume(aggregation, groups=4)
    with pytest.raises(ValueError, match=r"`groups` applies to aggregation='groupwise_correlation' only"):
        cost_volume(torch.rand(1, 2, 4, 8, 16), _rig(V=2), torch.ones(1, 2), aggregation, groups=4)
    assert CostVolume(aggregation).groups is None
    with pytest.raises(ValueError, match="`groups` must be"):
        CostVolume("groupwise_correlation")


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"features": torch.rand(1, 1, 4, 8, 16), "proj": _rig(V=1)}, ValueError, "V >= 2"),
        ({"features": torch.rand(1, 3, 8, 16)}, ValueError, r"`features` must have shape \(B, V, C, H, W\)"),
        ({"proj": _rig(V=2)}, ValueError, "`proj` has V=2"),
        ({"hypotheses": torch.ones(2, 2)}, ValueError, "`hypotheses` has B=2"),
        ({"hypotheses": torch.ones(1, 2, 4, 4)}, ValueError, "must match the feature size"),
        ({"features": torch.ones(1, 3, 4, 8, 16, dtype=torch.int32)}, TypeError, "`features` must be a floating"),
        ({"hypotheses": torch.tensor([[1.0, float("inf")]])}, ValueError, "`hypotheses` must be finite"),
        ({"hypotheses": torch.tensor([[0.0, 1.0]])}, ValueError, "`hypotheses` must be strictly positive"),
        ({"proj": torch.zeros(1, 3, 4, 4)}, ValueError, r"`proj` must be invertible.*index \(0, 0\)"),
        ({"aggregation": "median"}, ValueError, "`aggregation` must be one of"),
        ({"aggregation": "groupwise_correlation", "groups": 3}, ValueError, "`groups`=3 must divide"),
    ],
)
def test_bad_inputs(kwargs, error, match):
    args = {"features": torch.rand(1, 3, 4, 8, 16), "proj": _rig(), "hypotheses": torch.ones(1, 2)}
    args.update(kwargs)
    with pytest.raises(error, match=match):
        cost_volume(**args)
