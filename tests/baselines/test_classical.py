"""The classical plane sweep on analytic scenes with exact depth, against independent oracles."""

import math

import numpy as np
import pytest
import torch

from mvsblocks.baselines import ClassicalPlaneSweep, classical_plane_sweep, matching_cost_volume, plane_sweep
from mvsblocks.geometry import projection_matrices
from mvsblocks.synthetic import horizontal_rig, make_sample, render_plane_views

H, W, FOCAL, BASELINE = 48, 64, 50.0, 1.5
PLANES = (12.0 + 0.5 * torch.arange(48.0))[None]  # interval 0.5
INTERVAL = 0.5
#: at depth >= 12 no reference column u >= 8 leaves view 1 (shift f·b/z <= 6.25 px): the scored pixels
SEEN = (slice(None), slice(8, None))
GAIN, OFFSET = torch.tensor([1.0, 0.6, 1.5]).view(1, 3, 1, 1, 1), torch.tensor([0.0, 0.25, -0.2]).view(1, 3, 1, 1, 1)


def _rig():
    K, E = horizontal_rig(3, H, W, focal=FOCAL, baseline=BASELINE)
    return K, projection_matrices(K, E).float()[None], E


@pytest.fixture(scope="module")
def scenes():
    """``{name: (images (1, V, 3, H, W), proj, exact reference depth (H, W))}``: a fronto-parallel, a slanted plane."""
    K, proj, E = _rig()
    out = {}
    for name, normal in [("fronto-parallel", (0.0, 0.0, 1.0)), ("slanted", (math.sin(0.4), 0.1, math.cos(0.4)))]:
        views = render_plane_views(K, E, H, W, torch.tensor([0.0, 0.0, 20.0]), torch.tensor(normal))
        out[name] = (views.images[None], proj, views.depth[0])
    return out


def _within_one_interval(depth: torch.Tensor, truth: torch.Tensor) -> float:
    return float(((depth[0] - truth).abs()[SEEN] < INTERVAL).float().mean())


@pytest.mark.parametrize("cost", ["census", "zncc"])
@pytest.mark.parametrize("name", ["fronto-parallel", "slanted"])
def test_the_sweep_recovers_a_plane_to_one_interval(scenes, name, cost):
    images, proj, truth = scenes[name]
    out = classical_plane_sweep(images, proj, PLANES, cost=cost)
    assert _within_one_interval(out.depth, truth) > (0.98 if name == "fronto-parallel" else 0.95)
    assert out.confidence.min() >= 0 and out.confidence.max() <= 1


@pytest.mark.parametrize("name", ["fronto-parallel", "slanted"])
def test_zncc_and_census_ignore_a_per_view_gain_and_offset_and_the_variance_does_not(scenes, name):
    images, proj, truth = scenes[name]
    changed = images * GAIN + OFFSET  # the reference keeps gain 1, offset 0
    for cost in ("census", "zncc"):
        before = classical_plane_sweep(images, proj, PLANES, cost=cost)
        after = classical_plane_sweep(changed, proj, PLANES, cost=cost)
        assert float((before.index == after.index).float().mean()) > 0.99, cost
        assert _within_one_interval(after.depth, truth) > 0.95, cost
    before = classical_plane_sweep(images, proj, PLANES, cost="variance")
    after = classical_plane_sweep(changed, proj, PLANES, cost="variance")
    assert _within_one_interval(before.depth, truth) > 0.9
    assert _within_one_interval(after.depth, truth) < 0.85
    assert float((before.index == after.index).float().mean()) < 0.7


def test_the_stronger_sweep_beats_the_reference_baseline_on_a_random_scene():
    sample = make_sample(0, num_views=3, height=64, width=96, num_depth=64, with_points=False)
    proj = projection_matrices(sample.intrinsics, sample.extrinsics)[None]
    truth, mask = sample.depth_ms["stage3"], sample.mask_ms["stage3"]
    interval = float(sample.depth_values[1] - sample.depth_values[0])

    def accuracy(depth):
        return float(((depth[0] - truth).abs() < interval)[mask].float().mean())

    classical = accuracy(classical_plane_sweep(sample.images[None], proj, sample.depth_values[None]).depth)
    reference = accuracy(plane_sweep(sample.images[None], proj, sample.depth_values[None]))
    assert classical > 0.8 and classical > reference + 0.2


def test_texture_less_images_give_finite_output_and_zero_confidence():
    _, proj, _ = _rig()
    flat = torch.full((1, 3, 3, H, W), 0.4)
    for cost in ("census", "zncc", "variance"):
        for aggregation in ("none", "box", "guided"):
            out = classical_plane_sweep(flat, proj, PLANES, cost=cost, aggregation=aggregation)
            assert torch.isfinite(out.depth).all() and torch.isfinite(out.confidence).all()
            assert out.depth.min() >= PLANES.min() and out.depth.max() <= PLANES.max()
            assert out.confidence.max() == 0, (cost, aggregation)


def _parabola_depth(costs: np.ndarray, planes: np.ndarray, j: int) -> float:
    """The vertex of the parabola through three (inverse depth, cost) points, as a depth (np.polyfit)."""
    a, b, _ = np.polyfit(1.0 / planes[j - 1 : j + 2], costs[j - 1 : j + 2], 2)
    return float(1.0 / (-b / (2.0 * a)))


def test_streamed_winner_and_refinement_equal_the_whole_volume(scenes):
    images, proj, _ = scenes["slanted"]
    images = images.double()
    proj, planes = proj.double(), PLANES.double()
    volume = matching_cost_volume(images, proj, planes, cost="census")[0]
    index = volume.argmin(dim=0)
    for chunk in (1, 5, None):  # chunk borders between a winner and its neighbours
        out = classical_plane_sweep(images, proj, planes, cost="census", aggregation="none", depth_chunk=chunk)
        assert torch.equal(out.index[0], index)
        unrefined = classical_plane_sweep(images, proj, planes, cost="census", aggregation="none", subpixel=False)
        torch.testing.assert_close(unrefined.depth[0], planes[0, index])
    costs, planes_np = volume.numpy(), planes[0].numpy()
    interior = ((index > 0) & (index < len(planes_np) - 1)).nonzero()[:50]
    for y, x in interior.tolist():
        j = int(index[y, x])
        if costs[j - 1, y, x] == costs[j, y, x] == costs[j + 1, y, x]:
            continue  # flat: no vertex
        expected = _parabola_depth(costs[:, y, x], planes_np, j)
        low, high = sorted([(planes_np[j - 1] + planes_np[j]) / 2, (planes_np[j] + planes_np[j + 1]) / 2])
        assert float(out.depth[0, y, x]) == pytest.approx(min(max(expected, low), high), rel=1e-3, abs=2e-2)


def test_chunks_per_pixel_hypotheses_and_the_module_agree(scenes):
    images, proj, _ = scenes["fronto-parallel"]
    whole = classical_plane_sweep(images, proj, PLANES, cost="zncc", aggregation="guided")
    chunked = classical_plane_sweep(images, proj, PLANES, cost="zncc", aggregation="guided", depth_chunk=7)
    per_pixel = PLANES[..., None, None].expand(1, PLANES.shape[1], H, W).clone()
    pixelwise = classical_plane_sweep(images, proj, per_pixel, cost="zncc", aggregation="guided")
    module = ClassicalPlaneSweep(cost="zncc", aggregation="guided")(images, proj, PLANES)
    for other in (chunked, pixelwise, module):
        assert torch.equal(other.index, whole.index)
        torch.testing.assert_close(other.depth, whole.depth)
        torch.testing.assert_close(other.confidence, whole.confidence)


def test_a_view_that_sees_nothing_does_not_count(scenes):
    images, proj, _ = scenes["fronto-parallel"]
    away = proj.clone()
    away[0, 2, :3] = -away[0, 2, :3]  # the third camera now looks away: every sample is behind it
    # view 1 sees reference pixel u at depth z where u - f·b / z >= 0 (its border with a small margin)
    u = torch.arange(W, dtype=torch.float32)
    seen = (u - FOCAL * BASELINE / PLANES[0, :, None] > 0.01)[:, None, :].expand(-1, H, -1)
    for cost in ("census", "zncc", "variance"):
        two = matching_cost_volume(images[:, :2], proj[:, :2], PLANES, cost=cost)[0]
        three = matching_cost_volume(images, away, PLANES, cost=cost)[0]
        torch.testing.assert_close(three[seen], two[seen])
        if cost != "variance":  # (the variance's worst cost depends on every view's intensities)
            torch.testing.assert_close(three, two)


def test_bad_input_names_the_argument_and_the_expected_shape(scenes):
    images, proj, _ = scenes["fronto-parallel"]
    with pytest.raises(ValueError, match=r"`images` must hold V >= 2 views"):
        classical_plane_sweep(images[:, :1], proj[:, :1], PLANES)
    with pytest.raises(ValueError, match=r"`images` must have shape \(B, V, C, H, W\)"):
        classical_plane_sweep(images[0], proj, PLANES)
    with pytest.raises(ValueError, match="`window` must be odd"):
        classical_plane_sweep(images, proj, PLANES, window=4)
    with pytest.raises(ValueError, match=r"`radius` must be an integer >= 0"):
        classical_plane_sweep(images, proj, PLANES, radius=-1)
    with pytest.raises(ValueError, match="`eps` must be a finite number > 0"):
        classical_plane_sweep(images, proj, PLANES, eps=0.0)
    with pytest.raises(ValueError, match="`aggregation` must be one of"):
        ClassicalPlaneSweep(aggregation="median")
    with pytest.raises(ValueError, match="`cost` must be one of"):
        classical_plane_sweep(images, proj, PLANES, cost="sad")
    with pytest.raises(ValueError, match="`images` must be finite"):
        classical_plane_sweep(images.clone().fill_(float("nan")), proj, PLANES)
    with pytest.raises(ValueError, match="`hypotheses` has H=5"):
        classical_plane_sweep(images, proj, torch.rand(1, 4, 5, W) + 1.0)
    with pytest.raises(ValueError, match="`hypotheses` must be strictly positive"):
        classical_plane_sweep(images, proj, -PLANES)
