"""Cross-checks: synthetic renders against mvsblocks.geometry (shared conventions, no half-pixel offsets)."""

from __future__ import annotations

import torch

from mvsblocks.geometry import homography_warp, homography_warp_with_mask, projection_matrices
from mvsblocks.synthetic import SyntheticMVSDataset, dtu_like_rig, make_texture, render_plane_views

H, W = 64, 80


def test_homography_warp_at_the_true_depth_reproduces_the_reference():
    K, E = dtu_like_rig(3, H, W, seed=0)
    texture = make_texture(seed=2, scale=20 * 650 / float(K[0, 0, 0]))  # ~20 px waves: bilinear is accurate
    out = render_plane_views(
        K, E, H, W, torch.tensor([0.0, 0.0, 30.0]), torch.tensor([0.1, -0.2, -1.0]), texture=texture
    )
    proj = projection_matrices(K.float(), E.float())
    for src in (1, 2):
        warped = homography_warp_with_mask(
            out.images[src][None], proj[src][None], proj[0][None], out.depth[0][None, None]
        )
        valid = warped.mask[0, 0]
        assert float(valid.float().mean()) > 0.5
        error = (warped.warped[0, :, 0] - out.images[0]).abs()[:, valid]
        assert float(error.mean()) < 0.01
        # a wrong depth (5 % farther) does not reproduce it
        wrong = homography_warp(out.images[src][None], proj[src][None], proj[0][None], 1.05 * out.depth[0][None, None])
        assert float((wrong[0, :, 0] - out.images[0]).abs()[:, valid].mean()) > 3 * float(error.mean())


def test_plane_sweep_on_a_dataset_item_finds_the_reference_depth():
    # variance cost over raw intensities, 3x3 box aggregation, winner-take-all on the item's depth_values
    item = SyntheticMVSDataset(1, seed=3, num_views=3, height=64, width=96, num_depth=96)[0]
    proj = item["proj_matrices"]["stage3"]
    combined = projection_matrices(proj[:, 1, :3, :3], proj[:, 0])
    hypotheses, imgs = item["depth_values"][None], item["imgs"]
    volumes, masks = [imgs[0][:, None].expand(-1, hypotheses.shape[1], -1, -1)], []
    for v in (1, 2):
        out = homography_warp_with_mask(imgs[v][None], combined[v][None], combined[0][None], hypotheses)
        volumes.append(out.warped[0])
        masks.append(out.mask[0])
    cost = torch.stack(volumes).var(dim=0).sum(dim=0)  # (D, H, W)
    cost = torch.nn.functional.avg_pool2d(cost[None], 3, stride=1, padding=1)[0]
    winner = hypotheses[0][cost.argmin(dim=0)]
    gt = item["depth"]["stage3"]
    interval = float(hypotheses[0, 1] - hypotheses[0, 0])
    # pixels whose true point projects inside both source images (occlusions are not excluded)
    index = ((gt - hypotheses[0, 0]) / interval).round().long().clamp(0, hypotheses.shape[1] - 1)
    seen = torch.stack([m.gather(0, index[None])[0] for m in masks]).all(dim=0) & (item["mask"]["stage3"] > 0)
    error = (winner - gt)[seen] / interval
    assert float(seen.float().mean()) > 0.5
    assert abs(float(error.median())) < 0.5  # no bias: renderer and warp share the pixel convention
    assert float(error.abs().median()) <= 1.0
    assert float((error.abs() <= 2).float().mean()) > 0.55  # the rest: occlusions, borders, 0.2 px per plane
