"""A textured plane swept with no learned weights recovers its depth (the analytic oracle of the stack)."""

import pytest
import torch

from mvsblocks import CostVolume, soft_argmin
from mvsblocks.geometry import homography_warp, homography_warp_with_mask, projection_matrices
from mvsblocks.synthetic import dtu_like_rig, make_texture, render_plane_views

H, W = 96, 128


@pytest.mark.parametrize("normal", [(0.0, 0.0, -1.0), (0.25, -0.15, -1.0)], ids=["fronto", "slanted"])
def test_plane_sweep_recovers_the_plane_depth(normal):
    K, E = dtu_like_rig(5, H, W, seed=1)
    texture = make_texture(seed=4, scale=6 * 650 / float(K[0, 0, 0]))  # finest waves ~6 px
    views = render_plane_views(K, E, H, W, torch.tensor([0.0, 0.0, 0.0]), torch.tensor(normal), texture=texture)
    proj = projection_matrices(K, E).float()[None]
    gt = views.depth[0]
    lo, hi = float(gt.min()) - 40.0, float(gt.max()) + 40.0
    hypotheses = torch.linspace(lo, hi, 48)[None]  # a DTU stage-1 sweep: 48 planes
    interval = (hi - lo) / 47
    with torch.no_grad():
        cost = CostVolume()(views.images[None].float(), proj, hypotheses)  # raw RGB as features
    winner = hypotheses[0, cost.sum(1)[0].argmin(0)]
    # interior pixels: the true point projects inside every source image with a 2-pixel margin
    interior = torch.ones(H, W, dtype=torch.bool)
    for v in range(1, 5):
        out = homography_warp_with_mask(torch.zeros(1, 1, H, W), proj[:, v], proj[:, 0], gt[None, None])
        margin = (
            homography_warp(torch.ones(1, 1, H, W), proj[:, v], proj[:, 0], gt[None, None])[0, 0, 0] > 0.999
        )  # full bilinear support inside the image
        interior &= out.mask[0, 0] & margin
    interior[:2], interior[-2:], interior[:, :2], interior[:, -2:] = False, False, False, False
    assert interior.float().mean() > 0.5
    error = (winner - gt)[interior].abs()
    assert (error <= interval).float().mean() >= 0.99


def test_soft_argmin_of_a_sharp_sweep_is_subplane_accurate():
    K, E = dtu_like_rig(3, H, W, seed=2)
    texture = make_texture(seed=5, scale=6 * 650 / float(K[0, 0, 0]))
    views = render_plane_views(
        K, E, H, W, torch.tensor([0.0, 0.0, 10.0]), torch.tensor([0.0, 0.0, -1.0]), texture=texture
    )
    proj = projection_matrices(K, E).float()[None]
    z = float(views.depth[0].mean())
    hypotheses = torch.linspace(z - 24.0, z + 24.0, 49)[None]
    with torch.no_grad():
        cost = CostVolume()(views.images[None].float(), proj, hypotheses).sum(1)
    depth = soft_argmin(torch.softmax(-cost / 1e-3, dim=1), hypotheses)[0]
    centre = depth[H // 4 : -H // 4, W // 4 : -W // 4]
    assert (centre - views.depth[0][H // 4 : -H // 4, W // 4 : -W // 4]).abs().median() < 1.0
