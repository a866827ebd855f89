"""Ray casting and full scenes of mvsblocks.synthetic, against analytic oracles."""

from __future__ import annotations

import pytest
import torch

from mvsblocks.synthetic import (
    Box,
    ConstantTexture,
    Difficulty,
    Plane,
    Scene,
    Sphere,
    camera_rays,
    dtu_like_rig,
    make_texture,
    random_rotation,
    random_scene,
    render_depth,
    render_scene,
)

H, W = 64, 80
FOCAL = 120.0
# integer principal point, so that the optical axis is a pixel centre
K1 = torch.tensor([[[FOCAL, 0.0, 40.0], [0.0, FOCAL, 32.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)
E1 = torch.eye(4, dtype=torch.float64)[None]
BACKDROP = Plane((0.0, 0.0, 900.0), (0.0, 0.0, -1.0), make_texture(seed=0, scale=40.0))


def _pixel_grid() -> tuple[torch.Tensor, torch.Tensor]:
    v, u = torch.meshgrid(torch.arange(H, dtype=torch.float64), torch.arange(W, dtype=torch.float64), indexing="ij")
    return u, v


def test_sphere_depth_on_the_optical_axis_and_silhouette():
    centre, radius = torch.tensor([0.0, 0.0, 600.0], dtype=torch.float64), 50.0
    out = render_scene([BACKDROP, Sphere(centre, radius)], K1, E1, H, W, shading="none")
    assert float(out.depth[0, 32, 40]) == pytest.approx(550.0, abs=1e-4)
    # silhouette: the ray through (u, v) passes within `radius` of the centre
    u, v = _pixel_grid()
    rays = torch.stack([(u - 40) / FOCAL, (v - 32) / FOCAL, torch.ones_like(u)], dim=-1)
    distance = torch.linalg.cross(rays, centre.expand_as(rays)).norm(dim=-1) / rays.norm(dim=-1)
    on_sphere = out.depth[0] < 800
    clear = (distance - radius).abs() > 0.5  # away from the rim, where float rounding may flip a pixel
    assert torch.equal(on_sphere[clear], (distance < radius)[clear])
    assert torch.equal(out.depth[0][~on_sphere], torch.full_like(out.depth[0][~on_sphere], 900.0))


def test_box_in_front_of_backdrop_occludes_it():
    box = Box((0.0, 0.0, 600.0), (40.0, 30.0, 20.0), texture=ConstantTexture((1.0, 0.0, 0.0)))
    out = render_scene([BACKDROP, box], K1, E1, H, W, shading="none")
    u, v = _pixel_grid()
    # the front face z = 580 spans |x| <= 40, |y| <= 30; the camera sees no side face from inside the slab
    front = ((u - 40).abs() * 580 / FOCAL <= 40) & ((v - 32).abs() * 580 / FOCAL <= 30)
    margin = ((u - 40).abs() * 580 / FOCAL - 40).abs().lt(0.5) | ((v - 32).abs() * 580 / FOCAL - 30).abs().lt(0.5)
    clear = ~margin
    assert torch.equal((out.depth[0] < 800)[clear], front[clear])
    torch.testing.assert_close(out.depth[0][front & clear], torch.full_like(out.depth[0][front & clear], 580.0))
    assert torch.equal(
        out.images[0, :, front & clear], torch.tensor([[1.0], [0.0], [0.0]]).expand(3, int((front & clear).sum()))
    )


def _inside_box(points: torch.Tensor, box: Box) -> torch.Tensor:
    local = (points - box.center) @ box.rotation
    return (local.abs() <= box.half_extents).all(dim=-1)


def _inside_sphere(points: torch.Tensor, sphere: Sphere) -> torch.Tensor:
    return (points - sphere.center).norm(dim=-1) <= sphere.radius


@pytest.mark.parametrize("kind", ["box", "sphere"])
def test_hits_are_first_entries_into_the_solid(kind):
    # oracle: just before t the ray is outside the solid, just after it is inside, and a miss never enters
    gen = torch.Generator().manual_seed(0)
    if kind == "box":
        solid = Box((5.0, -8.0, 300.0), (30.0, 10.0, 20.0), random_rotation(gen))
        inside = _inside_box
    else:
        solid = Sphere((5.0, -8.0, 300.0), 25.0)
        inside = _inside_sphere
    rays = camera_rays(K1[0], E1[0], H, W)
    t, normal = solid.intersect(rays.origin, rays.directions)
    hit = torch.isfinite(t)
    assert 0.05 < float(hit.double().mean()) < 0.95
    eps = 1e-4
    points = rays.origin + t[hit, None] * rays.directions[hit]
    assert not bool(inside(points - eps * rays.directions[hit], solid).any())
    assert bool(inside(points + eps * rays.directions[hit], solid).all())
    # the normal points out of the solid: stepping along it leaves the solid
    assert not bool(inside(points + 1e-3 * normal[hit], solid).any())
    samples = torch.linspace(200.0, 400.0, 801, dtype=torch.float64)  # 0.25 mm steps through the solid's depth
    missed = rays.directions[~hit][::3]
    along = rays.origin + samples[None, :, None] * missed[:, None, :]
    assert not bool(inside(along.reshape(-1, 3), solid).any())


def test_rectangle_is_bounded():
    rect = Plane((0.0, 0.0, 500.0), (0.0, 0.0, -1.0), half_extents=(30.0, 20.0), axis_hint=(1.0, 0.0, 0.0))
    depth, mask = render_depth([rect], K1, E1, H, W)
    u, v = _pixel_grid()
    x, y = (u - 40) * 500 / FOCAL, (v - 32) * 500 / FOCAL
    clear = ((x.abs() - 30).abs() > 0.5) & ((y.abs() - 20).abs() > 0.5)
    assert torch.equal(mask[0][clear], ((x.abs() <= 30) & (y.abs() <= 20))[clear])
    assert bool((depth[0][mask[0]] == 500.0).all())


def _bilinear(image: torch.Tensor, uv: torch.Tensor) -> torch.Tensor:
    grid = torch.stack([2 * uv[:, 0] / (W - 1) - 1, 2 * uv[:, 1] / (H - 1) - 1], dim=-1).to(image.dtype)
    return torch.nn.functional.grid_sample(image[None, None], grid[None, None], align_corners=True)[0, 0, 0]


def _reproject(depth: torch.Tensor, K: torch.Tensor, E: torch.Tensor, src: int):
    """Back-project the reference depth and project into view ``src``: ``(uv (P, 2), z (P,))``."""
    u, v = _pixel_grid()
    rays = torch.stack([(u - K[0, 0, 2]) / K[0, 0, 0], (v - K[0, 1, 2]) / K[0, 1, 1], torch.ones_like(u)], -1)
    cam = (rays * depth[0].double()[..., None]).reshape(-1, 3)
    world = (cam - E[0, :3, 3]) @ E[0, :3, :3]
    src_cam = world @ E[src, :3, :3].T + E[src, :3, 3]
    uv = (src_cam @ K[src].T)[:, :2] / src_cam[:, 2:]
    return uv, src_cam[:, 2]


def test_reference_depth_reprojects_onto_consistent_source_depth():
    # occlusion-free: one slanted plane; inverse depth is affine in pixels, so its bilinear sample is exact
    K, E = dtu_like_rig(3, H, W, seed=2)
    plane = Plane((0.0, 10.0, 50.0), (0.2, -0.3, -1.0))
    depth, _ = render_depth([plane], K, E, H, W)
    for src in (1, 2):
        uv, z = _reproject(depth, K, E, src)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] <= W - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= H - 1)
        assert float(inside.double().mean()) > 0.5
        sampled = 1.0 / _bilinear(1.0 / depth[src].double(), uv[inside]).double()
        torch.testing.assert_close(sampled, z[inside], rtol=1e-5, atol=0)


def test_random_scene_views_are_mostly_consistent():
    # with occlusions, most (not all) reference pixels must agree with the nearest source pixel
    K, E = dtu_like_rig(2, H, W, seed=0)
    depth, _ = render_depth(random_scene(3), K, E, H, W)
    uv, z = _reproject(depth, K, E, 1)
    pix = uv.round().long()
    inside = (pix[:, 0] >= 0) & (pix[:, 0] < W) & (pix[:, 1] >= 0) & (pix[:, 1] < H)
    src_depth = depth[1][pix[inside, 1], pix[inside, 0]].double()
    agree = ((src_depth - z[inside]).abs() / z[inside]) < 0.01
    assert float(agree.double().mean()) > 0.85


def test_lambertian_shading_of_a_plane():
    albedo = ConstantTexture((0.8, 0.6, 0.4))
    plane = Plane((0.0, 0.0, 500.0), (0.0, 0.0, 1.0), albedo)  # normal away from the camera: flipped to face it
    lit = render_scene([plane], K1, E1, H, W, light_direction=(0.0, 0.0, -1.0), ambient=0.2)
    side = render_scene([plane], K1, E1, H, W, light_direction=(1.0, 0.0, 0.0), ambient=0.2)
    half = render_scene([plane], K1, E1, H, W, light_direction=(0.0, 1.0, -1.0), ambient=0.2)
    colour = torch.tensor([0.8, 0.6, 0.4])[:, None, None].expand(3, H, W)
    torch.testing.assert_close(lit.images[0], colour)
    torch.testing.assert_close(side.images[0], 0.2 * colour)
    torch.testing.assert_close(half.images[0], (0.2 + 0.8 * 0.5**0.5) * colour)


def test_render_scene_outputs_and_determinism():
    K, E = dtu_like_rig(2, H, W, seed=0)
    first = render_scene(random_scene(5), K, E, H, W)
    again = render_scene(random_scene(5), K, E, H, W)
    other = render_scene(random_scene(6), K, E, H, W)
    assert first.images.shape == (2, 3, H, W) and first.images.dtype == torch.float32
    assert first.depth.shape == (2, H, W) and first.depth.dtype == torch.float32
    assert bool(first.mask.all())  # the backdrop fills every view
    assert float(first.images.min()) >= 0 and float(first.images.max()) <= 1
    for a, b in zip(first, again):
        assert torch.equal(a, b)
    assert not torch.equal(first.images, other.images) and not torch.equal(first.depth, other.depth)
    depth, mask = render_depth(random_scene(5), K, E, H, W)
    assert torch.equal(depth, first.depth) and torch.equal(mask, first.mask)


def test_difficulty_knobs():
    flat = random_scene(0, Difficulty(textureless=1.0))
    assert all(isinstance(p.texture, ConstantTexture) for p in flat.primitives)
    K, E = dtu_like_rig(1, H, W, seed=0)
    out = render_scene(flat, K, E, H, W, shading="none")
    colours = out.images[0].reshape(3, -1).T.unique(dim=0)
    assert colours.shape[0] <= len(flat.primitives)  # one colour per primitive, without shading
    thin = random_scene(0, Difficulty(num_objects=0, thin_structures=3))
    boxes = [p for p in thin.primitives if isinstance(p, Box)]
    assert len(boxes) == 3 and all(float(b.half_extents.min()) <= 3.0 for b in boxes)
    near = render_depth(random_scene(1, Difficulty(num_objects=0)), K, E, H, W)[0]
    far = render_depth(random_scene(1, Difficulty(num_objects=0, depth_gap=300.0)), K, E, H, W)[0]
    assert float(far.min()) > float(near.max())
    low = random_scene(2, Difficulty(low_contrast=1.0, low_contrast_level=0.1))
    assert all(float(p.texture.half_range.max()) <= 0.05 + 1e-6 for p in low.primitives)
    ground = random_scene(0, Difficulty(num_objects=0, ground=True))
    assert len(ground.primitives) == 2 and float(ground.primitives[1].normal[1]) == -1.0


def test_scene_bad_arguments():
    with pytest.raises(ValueError, match="primitives"):
        Scene(())
    with pytest.raises(TypeError, match="primitives"):
        Scene((BACKDROP, "sphere"))
    with pytest.raises(ValueError, match="radius"):
        Sphere((0.0, 0.0, 0.0), -1.0)
    with pytest.raises(ValueError, match="half_extents"):
        Box((0.0, 0.0, 0.0), (1.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="rotation"):
        Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), rotation=2 * torch.eye(3))
    with pytest.raises(ValueError, match="center"):
        Sphere((0.0, 0.0), 1.0)
    with pytest.raises(ValueError, match="textureless"):
        Difficulty(textureless=1.5)
    with pytest.raises(ValueError, match="thin_structures"):
        Difficulty(thin_structures=-1)
    with pytest.raises(ValueError, match="shading"):
        render_scene([BACKDROP], K1, E1, H, W, shading="phong")
    with pytest.raises(ValueError, match="extrinsics"):
        render_scene([BACKDROP], K1, torch.eye(4), H, W)
    with pytest.raises(ValueError, match="width"):
        render_depth([BACKDROP], K1, E1, H, 0)
