"""A COLMAP model whose sparse points all lie on a near object, in front of a far background.

COLMAP keeps only well-triangulated points, so on narrow baselines the background often has none. The
model here is written from the exact poses with only the near object's points: a range read from them
stops far short of the background. The reconstruction must still get the background's depth right
(the probe widens the range), and say so in ``reconstruct.json``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from tests.apps.reconstruct.scene_helpers import NUM_VIEWS, H, Scene, W, write_colmap

from mvsblocks.apps.reconstruct import ReconstructConfig, reconstruct
from mvsblocks.io import read_pfm
from mvsblocks.synthetic import Plane, horizontal_rig, render_scene
from mvsblocks.synthetic.patterns import dead_leaves
from mvsblocks.synthetic.raster import RasterTexture

NEAR, FAR = 100.0, 400.0


def _scene() -> Scene:
    K, E = horizontal_rig(NUM_VIEWS, H, W, focal=80.0, baseline=6.0)
    gen = torch.Generator().manual_seed(3)
    near_texture = RasterTexture(dead_leaves(gen, 128), origin=(-40.0, -40.0, NEAR), texel=0.8)
    far_texture = RasterTexture(dead_leaves(gen, 192), origin=(-400.0, -300.0, FAR), texel=4.0)
    near = Plane((9.0, 0.0, NEAR), (0, 0, -1.0), near_texture, half_extents=(22.0, 18.0))  # the view centres
    background = Plane((0.0, 0.0, FAR), (0, 0, -1.0), far_texture)
    rendered = render_scene([near, background], K, E, H, W)
    depth = rendered.depth.double().numpy()
    K, E = K.double().numpy(), E.double().numpy()
    vs, us = np.mgrid[1:H:3, 1:W:3]
    points, visibility = [], []
    for v in range(NUM_VIEWS):  # back-project a grid of the near object's pixels only
        z = depth[v, vs, us]
        on_near = np.abs(z - NEAR) < 1.0
        pix = np.stack([us[on_near] * z[on_near], vs[on_near] * z[on_near], z[on_near]])
        world = np.linalg.inv(E[v]) @ np.vstack([np.linalg.inv(K[v]) @ pix, np.ones(pix.shape[1])])
        points.append(world[:3].T)
    xyz = np.concatenate(points)
    for v in range(NUM_VIEWS):
        cam = E[v, :3, :3] @ xyz.T + E[v, :3, 3:]
        uv = (K[v] @ cam)[:2] / cam[2]
        u, w = np.round(uv).astype(int)
        inside = (u >= 0) & (u < W) & (w >= 0) & (w < H)
        seen = np.zeros(len(xyz))
        seen[inside] = depth[v, w[inside], u[inside]]
        visibility.append(inside & (np.abs(seen - cam[2]) < 0.01 * cam[2]))
    images = rendered.images.permute(0, 2, 3, 1).double().numpy()
    return Scene(images, K, E, depth, xyz, np.stack(visibility))


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    scene = _scene()
    assert scene.depth.max() == FAR and (scene.depth == FAR).mean() > 0.5  # mostly background
    return scene, write_colmap(scene, tmp_path_factory.mktemp("open") / "ws", binary=True)


@pytest.mark.parametrize("method", ["network", "plane-sweep"])
def test_background_beyond_the_sparse_points_comes_out_right(workspace, tmp_path, method):
    scene, ws = workspace
    result = reconstruct(ws, tmp_path / "out", ReconstructConfig(method=method, num_views=4, device="cpu"))
    report = json.loads((result.out_dir / "reconstruct.json").read_text())["report"]
    view0 = report["ranges"]["0"]
    assert view0["sparse"]["hi"] < 1.5 * NEAR  # the points alone stop far short of the background
    assert view0["how"] == "sparse+probe" and view0["range"][1] > FAR
    depth = read_pfm(result.depth_paths[0])
    background = scene.depth[0] == FAR
    relative = np.abs(depth - FAR)[background] / FAR
    assert np.median(relative) < 0.05
    assert (relative < 0.1).mean() > 0.6


def test_given_depth_range_is_used_and_recorded(workspace, tmp_path):
    _, ws = workspace
    config = ReconstructConfig(method="plane-sweep", num_views=4, depth_range=(80.0, 500.0), device="cpu")
    result = reconstruct(ws, tmp_path / "out", config)
    ranges = json.loads((result.out_dir / "reconstruct.json").read_text())["report"]["ranges"]
    assert {tuple(r["range"]) for r in ranges.values()} == {(80.0, 500.0)}
    assert {r["how"] for r in ranges.values()} == {"depth_range"}
    depth = torch.from_numpy(read_pfm(result.depth_paths[0]).copy())
    assert float(depth.min()) >= 80.0 and float(depth.max()) <= 500.0
