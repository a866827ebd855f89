"""``aggregation="view_weighted_variance"``: the visible-view variance, each seeing source weighted by its match.

Oracles: a per-sample loop that projects every hypothesis' point by hand, weighs the seeing sources by the
formula and takes a two-pass weighted variance; closed forms for one matching and one mismatching source;
the visible-view variance where the weights are equal; invariance of the weights to the features' scale.
"""

import itertools
import math

import pytest
import torch

from mvsblocks.cost import VIEW_TEMPERATURE, CostVolume, cost_volume, view_weighted_variance_aggregation
from mvsblocks.cost.volume import prepare_cost_volume
from mvsblocks.models import DDRNet, DDRNetConfig
from tests.cost.test_cost_volume import _rig
from tests.cost.test_visible_variance import _integer_disparity_scene, _naive_over_seen_views, _wide_rig


def _weighted_variance(samples, weights):
    """Two-pass weighted population variance over the first axis (``samples (N, C)``, ``weights (N,)``)."""
    weights = weights / weights.sum()
    mean = (weights[:, None] * samples).sum(0)
    return (weights[:, None] * (samples - mean).square()).sum(0)


def _weighted_over_seen(samples, temperature=VIEW_TEMPERATURE):
    """The view-weighted variance of one sample: ``samples (1 + n, C)``, the reference then its n seeing sources."""
    ref, sources = samples[0], samples[1:]
    errors = [float((source - ref).square().mean()) for source in sources]
    mean_error = sum(errors) / len(errors)
    raw = [math.exp(-e / (temperature * mean_error)) if mean_error > 0 else 1.0 for e in errors]
    weights = [1.0] + [len(sources) * r / sum(raw) for r in raw]
    return _weighted_variance(samples, torch.tensor(weights, dtype=samples.dtype))


def _naive_view_weighted(features, P, hyp, temperature=VIEW_TEMPERATURE):
    """Loop over every sample: the seeing sources by projection, their weights by the formula."""
    return _naive_over_seen_views(features, P, hyp, lambda samples: _weighted_over_seen(samples, temperature))


def _wide_scene(seed, V):
    """Random ``V``-view features on :func:`_wide_rig` and three planes."""
    torch.manual_seed(seed)
    features = torch.rand(1, V, 3, 6, 10, dtype=torch.float64)
    return features, _wide_rig(V), torch.tensor([[1.5, 3.0, 6.0]], dtype=torch.float64)


@pytest.mark.parametrize("V", [3, 4])
def test_matches_a_per_sample_loop_over_the_weighted_views_that_see_it(V):
    features, P, hyp = _wide_scene(0, V)
    with torch.no_grad():
        out = cost_volume(features, P, hyp, "view_weighted_variance", depth_chunk=2)
        visible = cost_volume(features, P, hyp, "visible_variance")
    assert torch.allclose(out, _naive_view_weighted(features, P, hyp), atol=1e-12)
    assert not torch.allclose(out, visible, atol=1e-3)  # the weights do change the volume


@pytest.mark.parametrize("temperature", [0.5, 2.0])
def test_one_matching_and_one_mismatching_source_have_the_closed_form(temperature):
    torch.manual_seed(3)
    ref = torch.rand(1, 4, 1, 2, 3, dtype=torch.float64)
    delta = torch.randn(1, 4, 2, 2, 3, dtype=torch.float64)
    seen = torch.ones(1, 1, 2, 2, 3, dtype=torch.bool)
    pairs = [(ref.expand(1, 4, 2, 2, 3), seen), (ref + delta, seen)]
    out = view_weighted_variance_aggregation(ref, iter(pairs), 3, temperature=temperature)
    # e = (0, m), mean m / 2: u = (1, q) with q = exp(-2 / T), w_bad = 2q / (1 + q); the reference and the
    # matching source share one value, so Var = (w_bad / 3) (1 - w_bad / 3) δ²
    q = math.exp(-2.0 / temperature)
    share = 2 * q / (1 + q) / 3
    assert torch.allclose(out, share * (1 - share) * delta.square(), atol=1e-12)


def test_an_occluded_source_no_longer_hides_the_true_depth():
    features, P = _integer_disparity_scene()
    # an occluder in front of the surface in source 2 only, over what the reference sees at columns 4..11
    # (source 2 shifts by -4 at the true depth, so those are its columns 0..7)
    torch.manual_seed(4)
    features[0, 2, :, :, 0:8] = 0.5 + torch.rand(2, 4, 8, dtype=torch.float64)
    hyp = torch.tensor([[2.0, 3.0, 4.0, 5.0, 8.0]], dtype=torch.float64)
    with torch.no_grad():
        weighted = cost_volume(features, P, hyp, "view_weighted_variance")
        visible = cost_volume(features, P, hyp, "visible_variance")
    ref, occluder = features[:, 0, :, :, 4:12], features[:, 2, :, :, 0:8]
    q = math.exp(-2.0 / VIEW_TEMPERATURE)
    share = 2 * q / (1 + q) / 3
    expected = share * (1 - share) * (occluder - ref).square()
    assert torch.allclose(weighted[:, :, 2, :, 4:12], expected, atol=1e-12)
    assert (weighted[:, :, 2, :, 4:12] < visible[:, :, 2, :, 4:12]).all()  # 2 δ² / 9 there

    def found(volume):  # occluded pixels whose lowest mean cost is the true depth (of 32)
        return int((volume.mean(dim=1)[..., 4:12].argmin(dim=1) == 2).sum())

    # a spurious match of one source can still win a wrong depth, but far less often than the occluder
    assert found(weighted) >= 3 * found(visible) and found(weighted) >= 24


def test_equal_weights_give_the_visible_view_variance():
    torch.manual_seed(5)
    features = torch.rand(2, 2, 4, 8, 16, dtype=torch.float64)  # two views: one source, weight 1
    P2 = _rig(2, 2, dtype=torch.float64)
    hyp = torch.tensor([[2.0, 3.0, 5.0], [1.5, 2.5, 4.0]], dtype=torch.float64)
    with torch.no_grad():
        two = cost_volume(features, P2, hyp, "view_weighted_variance")
        assert torch.allclose(two, cost_volume(features, P2, hyp, "visible_variance"), atol=1e-12)
    ref = torch.rand(1, 3, 1, 2, 2, dtype=torch.float64)
    delta = torch.rand(1, 3, 1, 2, 2, dtype=torch.float64)
    seen = torch.ones(1, 1, 1, 2, 2, dtype=torch.bool)
    symmetric = [(ref + delta, seen), (ref - delta, seen)]  # equal mismatches, equal weights
    weighted = view_weighted_variance_aggregation(ref, iter(symmetric), 3)
    assert torch.allclose(weighted, 2 / 3 * delta.square(), atol=1e-12)  # var(r, r + δ, r - δ)


def test_very_high_temperatures_tend_to_the_visible_view_variance():
    features, P, hyp = _wide_scene(6, 4)
    with torch.no_grad():
        visible = cost_volume(features, P, hyp, "visible_variance")
        prepared_warps = list(prepare_cost_volume(features, P, "view_weighted_variance").seen_warped_views(hyp))
    hot = view_weighted_variance_aggregation(features[:, 0, :, None], iter(prepared_warps), 4, temperature=1e9)
    assert torch.allclose(hot, visible, atol=1e-9)


def test_scaling_the_features_scales_the_volume_by_the_square():
    features, P, hyp = _wide_scene(7, 3)
    with torch.no_grad():
        out = cost_volume(features, P, hyp, "view_weighted_variance")
        scaled = cost_volume(7.0 * features, P, hyp, "view_weighted_variance")
    assert torch.allclose(scaled, 49.0 * out, atol=1e-10)


def test_matching_views_and_no_seeing_source_are_finite():
    ref = torch.rand(1, 2, 1, 3, 4)
    seen = torch.ones(1, 1, 1, 3, 4, dtype=torch.bool)
    same = [(ref.clone(), seen), (ref.clone(), seen)]  # zero mismatch everywhere: no 0 / 0
    matched = view_weighted_variance_aggregation(ref, iter(same), 3)
    assert torch.isfinite(matched).all() and torch.allclose(matched, torch.zeros(1, 2, 1, 3, 4), atol=1e-6)
    unseen = torch.zeros_like(seen)
    volumes = [torch.rand(1, 2, 1, 3, 4), torch.rand(1, 2, 1, 3, 4)]
    out = view_weighted_variance_aggregation(ref, iter([(v, unseen) for v in volumes]), 3)
    expected = torch.stack([ref.expand_as(volumes[0]), *volumes]).var(dim=0, unbiased=False)  # the plain variance
    assert torch.allclose(out, expected, atol=1e-6)


def test_samples_no_source_sees_take_the_plain_variance_beside_seen_ones():
    torch.manual_seed(3)
    ref, volumes = torch.rand(1, 2, 1, 3, 4, dtype=torch.float64), torch.rand(3, 1, 2, 2, 3, 4, dtype=torch.float64)
    seen = torch.rand(3, 1, 1, 2, 3, 4) < 0.4
    seen[:, 0, 0, 0, 0, 0] = False  # at least one sample that no source sees
    out = view_weighted_variance_aggregation(ref, iter(zip(volumes, seen)), 4)
    for d, y, x in itertools.product(range(2), range(3), range(4)):
        samples = torch.stack([ref[0, :, 0, y, x], *volumes[:, 0, :, d, y, x]])
        sees = seen[:, 0, 0, d, y, x]
        if not sees.any():
            expected = samples.var(dim=0, unbiased=False)  # the zero-padded plain variance
        else:
            expected = _weighted_over_seen(torch.cat([samples[:1], samples[1:][sees]]))
        assert torch.allclose(out[0, :, d, y, x], expected, atol=1e-12), (d, y, x)
    assert (~seen.any(0)).sum() >= 1 and seen.any(0).sum() >= 1


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("temperature", [1e-3, 1e-6])
def test_tiny_temperatures_follow_the_best_source_without_underflow(temperature, dtype):
    # binary fractions, so that (r + δ) - r and (r - δ) - r are exactly ±δ in float32 too
    ref = torch.tensor([0.5, 0.25, 0.75], dtype=dtype).view(1, 3, 1, 1, 1)
    delta = torch.tensor([1 / 8, 3 / 64, 5 / 32], dtype=dtype).view(1, 3, 1, 1, 1)
    seen = torch.ones(1, 1, 1, 1, 1, dtype=torch.bool)
    # equal mismatches: equal weights at any temperature (exp(-1 / T) alone would underflow to 0)
    pairs = [(ref + delta, seen), (ref - delta, seen)]
    symmetric = view_weighted_variance_aggregation(ref, iter(pairs), 3, temperature=temperature)
    assert torch.allclose(symmetric, 2 / 3 * delta.square(), rtol=1e-6)
    # one matching source: all the weight on it, so the reference and two copies of it agree
    pairs = [(ref.clone(), seen), (ref + delta, seen)]
    far = view_weighted_variance_aggregation(ref, iter(pairs), 3, temperature=temperature)
    assert torch.allclose(far, torch.zeros_like(far), atol=1e-6)


def test_gradients_stay_finite_for_near_exact_matches_beside_an_unseen_source():
    ref = torch.zeros(1, 2, 1, 1, 1, requires_grad=True)
    close = torch.full((1, 2, 1, 1, 1), 1e-10, requires_grad=True)  # mismatch 1e-20, near float32's floor
    unseen = torch.full((1, 2, 1, 1, 1), 3.0, requires_grad=True)
    seen, hidden = torch.ones(1, 1, 1, 1, 1, dtype=torch.bool), torch.zeros(1, 1, 1, 1, 1, dtype=torch.bool)
    other = torch.full((1, 2, 1, 1, 1), 2e-10, requires_grad=True)
    pairs = [(close, seen), (unseen, hidden), (other, seen)]
    view_weighted_variance_aggregation(ref, iter(pairs), 4).sum().backward()
    for tensor in (ref, close, unseen, other):
        assert torch.isfinite(tensor.grad).all()
    assert torch.equal(unseen.grad, torch.zeros_like(unseen.grad))  # an unseen source does not enter


def test_the_shipped_weights_use_the_temperature_they_were_chosen_with():
    # docs/weights.md: T = 0.5 was chosen on the validation panel and phase 8 trained with it; changing the
    # constant changes the shipped model's outputs
    assert VIEW_TEMPERATURE == 0.5
    assert DDRNet.pretrained("synthetic").config.aggregation == "view_weighted_variance"


@pytest.mark.parametrize("temperature", [0.0, -1.0, float("nan")])
def test_a_bad_temperature_is_refused_by_name(temperature):
    ref = torch.rand(1, 2, 1, 3, 4)
    pairs = [(torch.rand(1, 2, 1, 3, 4), torch.ones(1, 1, 1, 3, 4, dtype=torch.bool))]
    with pytest.raises(ValueError, match="`temperature`"):
        view_weighted_variance_aggregation(ref, iter(pairs), 2, temperature=temperature)


def test_module_and_model_take_it_with_the_same_weights():
    cv = CostVolume("view_weighted_variance")
    assert cv.out_channels(8) == 8 and "view_weighted_variance" in repr(cv)
    plain = DDRNet(DDRNetConfig(num_hypotheses=(16, 8, 8)))
    weighted = DDRNet(DDRNetConfig(num_hypotheses=(16, 8, 8), aggregation="view_weighted_variance"))
    weighted.load_state_dict(plain.state_dict())  # no new parameters: variance weights load as they are
    assert weighted.state_dict().keys() == plain.state_dict().keys()
