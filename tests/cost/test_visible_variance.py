"""``aggregation="visible_variance"``: the variance over the views that see each sample.

Oracles: a per-sample loop that projects every hypothesis' point by hand and takes ``torch.var`` over the
views that see it; integer-disparity rigs whose costs are known exactly; the plain variance where every
view sees every sample. The chunked, autograd and streamed paths are in ``test_seen_variance_paths.py``.
"""

import pytest
import torch

from mvsblocks.cost import CostVolume, cost_volume, visible_variance_aggregation
from mvsblocks.geometry import homography_warp
from mvsblocks.models import DDRNet, DDRNetConfig
from tests._helpers import intrinsics, proj, rotation_y, translation
from tests.cost.test_cost_volume import _naive_variance, _rig


def _seen_by_projection(P_ref, P_src, depth, u, v, H, W):
    """Whether the reference pixel ``(u, v)`` at ``depth`` lands in front of and inside the source (by hand)."""
    point = torch.linalg.solve(P_ref, torch.tensor([u * depth, v * depth, depth, 1.0], dtype=P_ref.dtype))
    x, y, z, _ = (P_src @ point).tolist()
    if z <= 1e-6:
        return False
    return -1e-6 <= x / z <= W - 1 + 1e-6 and -1e-6 <= y / z <= H - 1 + 1e-6


def _naive_over_seen_views(features, P, hyp, reduce):
    """Loop over every sample: ``reduce(samples)`` over the reference and the views that see it (plain if none).

    ``samples`` is ``(N, C)``, the reference first, then each seeing source (found by projection).
    """
    B, V, C, H, W = features.shape
    D = hyp.shape[1]
    warped = [features[:, 0].unsqueeze(2).expand(B, C, D, H, W)]
    warped += [homography_warp(features[:, v], P[:, v], P[:, 0], hyp) for v in range(1, V)]
    plain = _naive_variance(features, P, hyp)
    out = torch.empty(B, C, D, H, W, dtype=features.dtype)
    for b in range(B):
        for d in range(D):
            for y in range(H):
                for x in range(W):
                    depth = float(hyp[b, d] if hyp.dim() == 2 else hyp[b, d, y, x])
                    seen = [0] + [v for v in range(1, V) if _seen_by_projection(P[b, 0], P[b, v], depth, x, y, H, W)]
                    if len(seen) == 1:
                        out[b, :, d, y, x] = plain[b, :, d, y, x]
                        continue
                    out[b, :, d, y, x] = reduce(torch.stack([warped[v][b, :, d, y, x] for v in seen]))
    return out


def _naive_visible_variance(features, P, hyp):
    """``torch.var`` over the reference and the views that see each sample (plain if none)."""
    return _naive_over_seen_views(features, P, hyp, lambda samples: samples.var(dim=0, unbiased=False))


def _wide_rig(V=3, H=6, W=10):
    """A rotated, translated rig wide enough that each source misses part of the reference."""
    K = intrinsics(12.0, (W - 1) / 2, (H - 1) / 2)
    poses = [
        torch.eye(4, dtype=torch.float64),
        rotation_y(0.2) @ translation(-0.9),
        rotation_y(-0.15) @ translation(0.7),
    ]
    return torch.stack([proj(K, poses[v % 3] @ translation(ty=0.05 * (v // 3))) for v in range(V)])[None]


@pytest.mark.parametrize("V", [3, 4])
def test_matches_a_per_sample_loop_over_the_views_that_see_it(V):
    torch.manual_seed(0)
    features = torch.rand(1, V, 3, 6, 10, dtype=torch.float64)
    P = _wide_rig(V)
    hyp = torch.tensor([[1.5, 3.0, 6.0]], dtype=torch.float64)
    expected = _naive_visible_variance(features, P, hyp)
    with torch.no_grad():
        out = cost_volume(features, P, hyp, "visible_variance", depth_chunk=2)
    assert torch.allclose(out, expected, atol=1e-12)
    assert not torch.allclose(out, _naive_variance(features, P, hyp), atol=1e-3)  # the rig does leave views out


def _integer_disparity_scene(z_true=4.0, f=20.0, b=0.8, H=4, W=16, C=2):
    """A fronto-parallel textured plane at ``z_true`` seen by a reference and sources shifted by ±b.

    The source at ``tx`` sees the reference pixel ``u`` at ``u + f·tx/z``; here that shift is ±4 pixels at
    ``z_true``, so the true depth's samples are exact copies of the reference where they are inside.
    """
    torch.manual_seed(1)
    texture = 0.5 + torch.rand(C, H, W + 16, dtype=torch.float64)  # texture column u + 8 <-> reference pixel u
    K = intrinsics(f, (W - 1) / 2, (H - 1) / 2)
    shifts = [0.0, b, -b]
    views = []
    for tx in shifts:
        disparity = round(f * tx / z_true)
        views.append(texture[:, :, 8 - disparity : 8 - disparity + W])  # S(u') = T(u' - disparity)
    features = torch.stack(views)[None]
    P = torch.stack([proj(K, translation(tx)) for tx in shifts])[None]
    return features, P


def test_the_true_depth_costs_nothing_also_where_one_source_misses_the_pixel():
    features, P = _integer_disparity_scene()
    hyp = torch.tensor([[2.0, 4.0, 5.0, 8.0]], dtype=torch.float64)
    with torch.no_grad():
        visible = cost_volume(features, P, hyp, "visible_variance")
        plain = cost_volume(features, P, hyp, "variance")
    assert torch.allclose(visible[:, :, 1], torch.zeros_like(visible[:, :, 1]), atol=1e-12)
    assert (visible.mean(dim=1).argmin(dim=1) == 1).all()
    ref = features[:, 0]
    # the plain variance scores the zero padding: var(ref, ref, 0) = 2 ref² / 9 where one source misses
    border = ref[..., 12:].square() * 2 / 9
    assert torch.allclose(plain[:, :, 1, :, 12:], border, atol=1e-12)
    assert torch.allclose(plain[:, :, 1, :, :4], ref[..., :4].square() * 2 / 9, atol=1e-12)
    assert torch.allclose(plain[:, :, 1, :, 4:12], visible[:, :, 1, :, 4:12], atol=1e-12)


def test_a_source_that_sees_nothing_is_left_out_and_no_source_falls_back_to_the_plain_variance():
    features, P = _integer_disparity_scene()
    behind = rotation_y(torch.pi)  # the camera looks away from every point of the reference
    K = intrinsics(20.0, 7.5, 1.5)
    P_away = P.clone()
    P_away[0, 2] = proj(K, behind)
    ref = features[:, 0]
    features_same = torch.stack([ref, ref, features[:, 2]], dim=1)
    P_same = P_away.clone()
    P_same[0, 1] = P[0, 0]  # source 1 is the reference camera with the reference's features
    hyp = torch.tensor([[3.0, 4.0]], dtype=torch.float64)
    with torch.no_grad():
        visible = cost_volume(features_same, P_same, hyp, "visible_variance")
        P_none = P_away.clone()
        P_none[0, 1] = proj(K, behind)
        fallback = cost_volume(features, P_none, hyp, "visible_variance")
    assert torch.allclose(visible, torch.zeros_like(visible), atol=1e-12)  # var(ref, ref): the third is unseen
    expected = (ref.square() * 2 / 9)[:, :, None].expand_as(fallback)  # var(ref, 0, 0)
    assert torch.allclose(fallback, expected, atol=1e-12)


def test_two_views_and_fully_seen_samples_give_the_plain_variance():
    features = torch.rand(2, 2, 4, 8, 16, dtype=torch.float64)
    P = _rig(2, 2, dtype=torch.float64)
    hyp = torch.tensor([[2.0, 3.0, 5.0], [1.5, 2.5, 4.0]], dtype=torch.float64)
    with torch.no_grad():
        assert torch.allclose(
            cost_volume(features, P, hyp, "visible_variance"), cost_volume(features, P, hyp), atol=1e-12
        )
    every = torch.rand(1, 4, 4, 8, 16, dtype=torch.float64)
    P_same = _rig(1, 1, dtype=torch.float64).expand(1, 4, 4, 4)  # every source is the reference camera
    with torch.no_grad():
        visible = cost_volume(every, P_same, hyp[:1], "visible_variance")
    assert torch.allclose(visible, every.var(dim=1, unbiased=False)[:, :, None].expand_as(visible), atol=1e-12)


def test_the_function_leaves_out_exactly_the_unseen_samples():
    ref = torch.tensor([1.0, 3.0]).view(1, 2, 1, 1, 1)
    seen = torch.tensor([True, False]).view(1, 1, 2, 1, 1)
    pairs = [(torch.full((1, 2, 2, 1, 1), 2.0), torch.ones_like(seen)), (torch.full((1, 2, 2, 1, 1), 5.0), seen)]
    out = visible_variance_aggregation(ref, iter(pairs), 3)
    expected_seen = torch.stack(
        [torch.tensor([1.0, 2, 5]).var(unbiased=False), torch.tensor([3.0, 2, 5]).var(unbiased=False)]
    )
    expected_unseen = torch.stack(
        [torch.tensor([1.0, 2]).var(unbiased=False), torch.tensor([3.0, 2]).var(unbiased=False)]
    )
    assert torch.allclose(out[0, :, 0, 0, 0], expected_seen) and torch.allclose(out[0, :, 1, 0, 0], expected_unseen)


def test_module_and_model_take_it_with_the_same_weights():
    cv = CostVolume("visible_variance")
    assert cv.out_channels(8) == 8 and "visible_variance" in repr(cv)
    plain = DDRNet(DDRNetConfig(num_hypotheses=(16, 8, 8)))
    visible = DDRNet(DDRNetConfig(num_hypotheses=(16, 8, 8), aggregation="visible_variance"))
    visible.load_state_dict(plain.state_dict())  # no new parameters: variance weights fine-tune as they are
    assert visible.state_dict().keys() == plain.state_dict().keys()
