"""The classical match check of a given depth map, on analytic plane scenes with exact depth."""

import math

import pytest
import torch

from mvsblocks.baselines import classical_plane_sweep, match_confidence
from mvsblocks.geometry import projection_matrices
from mvsblocks.synthetic import horizontal_rig, render_plane_views

H, W, FOCAL, BASELINE = 48, 64, 50.0, 1.5
NEAR, FAR = torch.tensor([12.0]), torch.tensor([40.0])
#: at depth >= 12 no reference column u >= 8 leaves view 1 (shift f·b/z <= 6.25 px)
SEEN = (slice(None), slice(8, None))


NORMALS = [(0.0, 0.0, 1.0), (math.sin(0.4), 0.1, math.cos(0.4))]


@pytest.fixture(scope="module", params=NORMALS, ids=["fronto", "slanted"])
def scene(request):
    K, E = horizontal_rig(3, H, W, focal=FOCAL, baseline=BASELINE)
    views = render_plane_views(K, E, H, W, torch.tensor([0.0, 0.0, 20.0]), torch.tensor(request.param))
    return views.images[None], projection_matrices(K, E).float()[None], views.depth[0]


def test_the_true_depth_scores_high_and_wrong_depths_low(scene):
    images, proj, truth = scene
    right = match_confidence(images, proj, truth[None], NEAR, FAR)[0][SEEN]
    for factor in (0.8, 1.25):  # several pixels of disparity off
        wrong = match_confidence(images, proj, truth[None] * factor, NEAR, FAR)[0][SEEN]
        assert float((right > wrong).float().mean()) > 0.95
    assert float(right.median()) > 0.5


def test_at_the_sweeps_winner_it_is_the_sweeps_own_ratio_over_other_planes(scene):
    """Invariant: the same 1 - c(d)/c_mean, so a depth that wins the sweep scores at least its mean plane."""
    images, proj, _ = scene
    planes = (1.0 / torch.linspace(1 / 12.0, 1 / 40.0, 64))[None]
    sweep = classical_plane_sweep(images, proj, planes, aggregation="box", subpixel=False)
    conf = match_confidence(images, proj, sweep.depth, NEAR, FAR)[0][SEEN]
    assert bool(((conf >= 0) & (conf <= 1)).all())
    assert float((conf > 0.3).float().mean()) > 0.9


def test_a_textureless_scene_scores_zero_everywhere():
    """Every depth matches a flat image alike: no evidence for any depth."""
    K, E = horizontal_rig(3, H, W, focal=FOCAL, baseline=BASELINE)
    images = torch.full((1, 3, 3, H, W), 0.5)
    conf = match_confidence(images, projection_matrices(K, E).float()[None], torch.full((1, H, W), 20.0), NEAR, FAR)
    assert float(conf.abs().max()) == 0.0


def test_pixels_without_depth_score_zero(scene):
    images, proj, truth = scene
    depth = truth[None].clone()
    depth[0, :, 30:] = 0.0
    depth[0, :5] = float("nan")
    conf = match_confidence(images, proj, depth, NEAR, FAR)
    assert float(conf[0, :, 30:].abs().max()) == 0.0 and float(conf[0, :5].abs().max()) == 0.0
    assert not torch.isnan(conf).any()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"near": torch.tensor([40.0]), "far": torch.tensor([12.0])}, "near"),
        ({"near": torch.tensor([0.0]), "far": torch.tensor([12.0])}, "near"),
        ({"num_planes": 1}, "num_planes"),
        ({"radius": -1}, "radius"),
        ({"depth": torch.ones(1, H, W + 1)}, "depth"),
        ({"near": torch.tensor([12.0, 13.0])}, "near"),
    ],
)
def test_bad_arguments_are_refused_by_name(scene, kwargs, match):
    images, proj, truth = scene
    args = {"images": images, "proj": proj, "depth": truth[None], "near": NEAR, "far": FAR} | kwargs
    with pytest.raises(ValueError, match=match):
        match_confidence(**args)
