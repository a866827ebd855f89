"""Planes, textures and rigs of mvsblocks.synthetic, each against an analytic oracle."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from mvsblocks.synthetic import (
    ConstantTexture,
    dtu_like_rig,
    horizontal_rig,
    look_at,
    make_texture,
    render_plane_views,
)

H, W = 64, 80


def _world_to_camera(E: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    return points @ E[:3, :3].T + E[:3, 3]


def _camera_to_world(E: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    return (points - E[:3, 3]) @ E[:3, :3]


def _pixel_rays(K: torch.Tensor) -> torch.Tensor:
    """``K^-1 [u, v, 1]`` for every pixel, ``(H, W, 3)`` float64 (a naive oracle, not the renderer's code)."""
    v, u = torch.meshgrid(torch.arange(H, dtype=torch.float64), torch.arange(W, dtype=torch.float64), indexing="ij")
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    return torch.stack([(u - cx) / fx, (v - cy) / fy, torch.ones_like(u)], dim=-1)


def test_fronto_parallel_plane_depth_is_constant():
    K, E = horizontal_rig(3, H, W, focal=100.0, baseline=10.0, distance=200.0)
    out = render_plane_views(K, E, H, W, torch.tensor([0.0, 0.0, 300.0]), torch.tensor([0.0, 0.0, -1.0]))
    assert out.images.shape == (3, 3, H, W) and out.images.dtype == torch.float32
    assert out.depth.shape == (3, H, W) and out.depth.dtype == torch.float32
    assert out.mask.dtype == torch.bool and bool(out.mask.all())
    assert torch.equal(out.depth, torch.full((3, H, W), 500.0))
    assert float(out.images.min()) >= 0.0 and float(out.images.max()) <= 1.0


@pytest.mark.parametrize("antialias", [True, False])
def test_horizontal_rig_shifts_by_f_b_over_z(antialias):
    # f * b / z = 100 * 10 / 500 = 2 px per view: view i is the reference shifted left by 2 i pixels, exactly
    K, E = horizontal_rig(3, H, W, focal=100.0, baseline=10.0)
    out = render_plane_views(
        K,
        E,
        H,
        W,
        torch.tensor([0.0, 0.0, 500.0]),
        torch.tensor([0.0, 0.0, 1.0]),
        seed=3,
        antialias=antialias,
    )
    for i in (1, 2):
        shift = 2 * i
        torch.testing.assert_close(out.images[i, :, :, : W - shift], out.images[0, :, :, shift:], atol=1e-5, rtol=0)
        assert not torch.allclose(out.images[i], out.images[0], atol=1e-2)


def test_slanted_plane_depth_matches_analytic_formula():
    K, E = dtu_like_rig(3, H, W, seed=4)
    point = torch.tensor([10.0, -20.0, 30.0], dtype=torch.float64)
    normal = torch.nn.functional.normalize(torch.tensor([0.3, -0.2, -1.0], dtype=torch.float64), dim=0)
    out = render_plane_views(K, E, H, W, point, normal)
    for view in range(3):
        # in camera coordinates the plane is n_c · X = c_c: ray r = K^-1 [u, v, 1] has depth c_c / (n_c · r)
        n_cam = E[view, :3, :3] @ normal
        c_cam = float(n_cam @ _world_to_camera(E[view], point))
        expected = c_cam / (_pixel_rays(K[view]) @ n_cam)
        assert bool((expected > 0).all())
        torch.testing.assert_close(out.depth[view].double(), expected, rtol=1e-6, atol=0)


def test_plane_behind_or_beside_camera_is_masked():
    K, E = horizontal_rig(1, H, W, focal=100.0, baseline=1.0)
    behind = render_plane_views(K, E, H, W, torch.tensor([0.0, 0.0, -100.0]), torch.tensor([0.0, 0.0, 1.0]))
    assert not bool(behind.mask.any())
    assert bool((behind.depth == 0).all()) and bool((behind.images == 0).all())
    # the plane x = 50 is hit, in front of the camera, exactly by the rays with u > cx
    side = render_plane_views(K, E, H, W, torch.tensor([50.0, 0.0, 0.0]), torch.tensor([1.0, 0.0, 0.0]))
    u = torch.arange(W, dtype=torch.float64).expand(H, W)
    assert torch.equal(side.mask[0], u > K[0, 0, 2])
    expected = 50.0 * K[0, 0, 0] / (u - K[0, 0, 2])
    torch.testing.assert_close(side.depth[0][side.mask[0]].double(), expected[side.mask[0]], rtol=1e-6, atol=0)


def _bilinear(image: torch.Tensor, uv: torch.Tensor) -> torch.Tensor:
    """Sample ``image (C, H, W)`` at pixel coordinates ``uv (N, 2)`` (integer centres), ``(N, C)``."""
    grid = torch.stack([2 * uv[:, 0] / (W - 1) - 1, 2 * uv[:, 1] / (H - 1) - 1], dim=-1).float()
    return F.grid_sample(image[None], grid[None, None], align_corners=True)[0, :, 0].T


def test_same_world_point_has_same_colour_in_two_views():
    K, E = dtu_like_rig(2, H, W, seed=1)
    point, normal = torch.tensor([0.0, 0.0, 40.0]), torch.tensor([0.2, 0.1, -1.0])
    # a coarse texture (shortest wavelength ~20 px) so that bilinear sampling of the source is accurate
    texture = make_texture(seed=5, scale=20 * 650 / float(K[0, 0, 0]))
    out = render_plane_views(K, E, H, W, point, normal, texture=texture, antialias=False)
    ref_cam = _pixel_rays(K[0]) * out.depth[0].double()[..., None]
    world = _camera_to_world(E[0], ref_cam.reshape(-1, 3))
    # the reference pixel's colour is exactly the texture at its world point
    torch.testing.assert_close(out.images[0].permute(1, 2, 0).reshape(-1, 3), texture(world), atol=1e-5, rtol=0)
    src_cam = _world_to_camera(E[1], world)
    uv = (src_cam @ K[1].T)[:, :2] / src_cam[:, 2:]
    inside = (uv[:, 0] >= 0) & (uv[:, 0] <= W - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= H - 1)
    assert float(inside.float().mean()) > 0.5
    sampled = _bilinear(out.images[1], uv[inside])
    error = (sampled - texture(world[inside])).abs()
    assert float(error.mean()) < 0.01 and float(error.max()) < 0.08


def test_plane_sweep_on_raw_intensities_recovers_the_depth():
    # winner-take-all over SSD of 5x5 windows, with sub-pixel shifts: the texture must be unambiguous
    K, E = horizontal_rig(3, H, W, focal=100.0, baseline=30.0)
    out = render_plane_views(K, E, H, W, torch.tensor([0.0, 0.0, 480.0]), torch.tensor([0.0, 0.0, 1.0]), seed=7)
    hypotheses = torch.arange(400.0, 600.0, 4.0)
    base = torch.stack(torch.meshgrid(torch.arange(H), torch.arange(W), indexing="ij")[::-1], dim=-1).double()
    costs = []
    for depth in hypotheses:
        cost = torch.zeros(H, W)
        for i in (1, 2):
            uv = base.clone()
            uv[..., 0] -= i * 100.0 * 30.0 / float(depth)
            warped = _bilinear(out.images[i], uv.reshape(-1, 2)).T.reshape(3, H, W)
            cost += (warped - out.images[0]).square().sum(0)
        costs.append(F.avg_pool2d(cost[None, None], 5, stride=1, padding=2)[0, 0])
    winner = hypotheses[torch.stack(costs).argmin(dim=0)]
    interior = (slice(2, H - 2), slice(18, W - 2))  # view 2 samples u - 15 at the nearest hypothesis
    assert float(((winner - 480.0).abs() <= 4.0)[interior].float().mean()) > 0.99


def test_texture_is_deterministic_bounded_and_band_limited():
    points = torch.rand(500, 3, generator=torch.Generator().manual_seed(0)) * 200
    first, again, other = (
        make_texture(seed=1, scale=4.0),
        make_texture(seed=1, scale=4.0),
        make_texture(seed=2),
    )
    assert torch.equal(first(points), again(points))
    assert not torch.allclose(first(points), other(points))
    rgb = first(points)
    assert rgb.shape == (500, 3) and float(rgb.min()) >= 0 and float(rgb.max()) <= 1
    assert float(rgb.std()) > 0.1  # high contrast
    assert first.min_wavelength >= 4.0 - 1e-4
    flat = make_texture(seed=1, scale=4.0, contrast=0.0)(points)
    assert torch.allclose(flat, flat[:1].expand_as(flat))
    assert torch.equal(ConstantTexture((0.1, 0.2, 0.3))(points), torch.tensor([0.1, 0.2, 0.3]).expand(500, 3))


def test_texture_antialiasing_attenuates_with_the_footprint():
    texture = make_texture(seed=0, scale=4.0)
    points = torch.rand(2000, 3, generator=torch.Generator().manual_seed(1)) * 300
    points[:, 2] = 50.0  # on the plane z = 50
    tiny = torch.zeros(2000, 2, 3)
    huge = torch.zeros(2000, 2, 3)
    huge[:, 0, 0] = huge[:, 1, 1] = 100.0  # pixel steps of 100 mm along x and y: the pattern averages out
    torch.testing.assert_close(texture(points, tiny), texture(points), atol=1e-6, rtol=0)
    assert float(texture(points, huge).std(dim=0).max()) < 0.15 * float(texture(points).std(dim=0).min())


def test_horizontal_rig_layout():
    K, E = horizontal_rig(3, H, W, focal=120.0, baseline=-5.0, distance=100.0)
    assert K.shape == (3, 3, 3) and E.shape == (3, 4, 4)
    assert K[0].tolist() == [[120.0, 0.0, (W - 1) / 2], [0.0, 120.0, (H - 1) / 2], [0.0, 0.0, 1.0]]
    centres = -torch.einsum("vji,vj->vi", E[:, :3, :3], E[:, :3, 3])
    torch.testing.assert_close(centres, torch.tensor([[0.0, 0, -100], [-5, 0, -100], [-10, 0, -100]]).double())
    assert torch.equal(E[:, :3, :3], torch.eye(3, dtype=torch.float64).expand(3, 3, 3))


def test_dtu_like_rig_geometry():
    target = torch.tensor([10.0, -5.0, 20.0], dtype=torch.float64)
    K, E = dtu_like_rig(5, H, W, distance=650.0, target=target.tolist(), seed=3)
    assert torch.equal(E[0, :3, :3], torch.eye(3, dtype=torch.float64))
    rot = E[:, :3, :3]
    torch.testing.assert_close(rot @ rot.transpose(1, 2), torch.eye(3, dtype=torch.float64).expand(5, 3, 3))
    torch.testing.assert_close(torch.linalg.det(rot), torch.ones(5, dtype=torch.float64))
    centres = -torch.einsum("vji,vj->vi", rot, E[:, :3, 3])
    torch.testing.assert_close((centres - target).norm(dim=-1), torch.full((5,), 650.0, dtype=torch.float64))
    # the target sits on every optical axis, at depth `distance`
    cam = torch.einsum("vij,j->vi", rot, target) + E[:, :3, 3]
    torch.testing.assert_close(cam, torch.tensor([0.0, 0.0, 650.0], dtype=torch.float64).expand(5, 3))
    axes = rot[:, 2]  # optical axes in world
    angles = torch.rad2deg(torch.acos((axes[1:] @ axes[0]).clamp(-1, 1)))
    assert bool(((angles >= 5.0 - 1e-6) & (angles <= 15.0 + 1e-6)).all())
    assert torch.equal(dtu_like_rig(5, H, W, seed=3)[1], dtu_like_rig(5, H, W, seed=3)[1])
    assert not torch.equal(dtu_like_rig(5, H, W, seed=3)[1], dtu_like_rig(5, H, W, seed=4)[1])
    assert math.isclose(float(K[0, 0, 0]), 1446.0 / 640.0 * W)


def test_look_at_points_the_camera_at_the_target():
    E = look_at((100.0, -50.0, -600.0), (0.0, 0.0, 0.0))
    cam = E[:3, :3] @ torch.zeros(3, dtype=torch.float64) + E[:3, 3]
    assert abs(float(cam[0])) < 1e-9 and abs(float(cam[1])) < 1e-9 and float(cam[2]) > 0


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"intrinsics": torch.eye(3)}, "intrinsics"),
        ({"extrinsics": torch.eye(4).expand(2, 4, 4)}, "extrinsics"),
        ({"height": 0}, "height"),
        ({"plane_point": torch.zeros(2)}, "plane_point"),
        ({"plane_normal": torch.zeros(3)}, "plane_normal"),
    ],
)
def test_render_plane_views_bad_arguments(kwargs, name):
    K, E = horizontal_rig(1, H, W, focal=100.0, baseline=1.0)
    args = {
        "intrinsics": K,
        "extrinsics": E,
        "height": H,
        "width": W,
        "plane_point": torch.tensor([0.0, 0.0, 500.0]),
        "plane_normal": torch.tensor([0.0, 0.0, 1.0]),
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        render_plane_views(**args)


def test_rig_and_texture_bad_arguments():
    with pytest.raises(ValueError, match="num_views"):
        horizontal_rig(0, H, W, focal=100.0, baseline=1.0)
    with pytest.raises(ValueError, match="baseline"):
        horizontal_rig(2, H, W, focal=100.0, baseline=0.0)
    with pytest.raises(ValueError, match="focal"):
        horizontal_rig(2, H, W, focal=-1.0, baseline=1.0)
    with pytest.raises(ValueError, match="max_angle"):
        dtu_like_rig(3, H, W, min_angle=20.0, max_angle=10.0)
    with pytest.raises(ValueError, match="contrast"):
        make_texture(contrast=2.0)
    with pytest.raises(ValueError, match="scale"):
        make_texture(scale=0.0)
    with pytest.raises(ValueError, match="points"):
        make_texture()(torch.zeros(4, 2))
