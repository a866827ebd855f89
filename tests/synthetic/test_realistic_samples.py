"""make_realistic_sample, RealisticMVSDataset and the Realism knobs: exact geometry, determinism, texture split.

Oracles: the analytic surface equations of the scene's primitives (every back-projected reference pixel lies
on one, and no primitive is hit before it), the stride convention of sample.py, bitwise reproducibility
from the seed, the train/held-out source lists, the documented bounds and validation messages.
"""

from __future__ import annotations

import dataclasses
import re

import pytest
import torch

from mvsblocks.synthetic import (
    CONDITIONS,
    PLANE_COUNTS,
    STAGE_SCALES,
    TEXTURE_SOURCES,
    Box,
    Plane,
    Realism,
    RealisticMVSDataset,
    Sphere,
    condition,
    item_seed,
    make_realistic_sample,
    realistic_shape,
)
from mvsblocks.synthetic import cluttered as cluttered_module
from mvsblocks.synthetic import patterns as patterns_module

pytestmark = pytest.mark.usefixtures("one_thread")

H, W = 32, 64
SMALL = {"num_views": 2, "height": H, "width": W, "num_depth": 8}
TOL = 1e-4  # relative to depth; float32 depth and cameras are exact to ~1e-6 here


def _tensors_equal(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_tensors_equal(a[k], b[k]) for k in a)
    return torch.equal(a, b)


def _samples_equal(a, b) -> bool:
    return (
        torch.equal(a.images, b.images)
        and torch.equal(a.intrinsics, b.intrinsics)
        and torch.equal(a.extrinsics, b.extrinsics)
        and _tensors_equal(a.depth_ms, b.depth_ms)
        and _tensors_equal(a.mask_ms, b.mask_ms)
        and torch.equal(a.depth_values, b.depth_values)
        and torch.equal(a.points, b.points)
    )


# ------------------------------------------------------------------------------------ surface equations


def _surface_residual(prim, points: torch.Tensor) -> torch.Tensor:
    """Distance-like residual ``(P,)`` of world ``points`` to the surface of ``prim``, from its equations."""
    if isinstance(prim, Plane):  # n.(X - p) = 0, inside the rectangle if bounded
        offset = points - prim.point
        residual = (offset @ prim.normal).abs()
        if prim.half_extents is not None:
            outside = ((offset @ prim.axes.T).abs() - prim.half_extents).clamp_min(0.0).amax(dim=-1)
            residual = torch.maximum(residual, outside)
        return residual
    if isinstance(prim, Sphere):  # |X - c| = r
        return ((points - prim.center).norm(dim=-1) - prim.radius).abs()
    assert isinstance(prim, Box)  # max_i (|R^T (X - c)|_i - half_i) = 0
    local = (points - prim.center) @ prim.rotation
    return (local.abs() - prim.half_extents).amax(dim=-1).abs()


def _reference_geometry(sample):
    """Back-projected masked reference pixels: ``(X (P, 3), depth (P,), origin (3,), directions (P, 3))``."""
    K, E = sample.intrinsics[0].double(), sample.extrinsics[0].double()
    depth, mask = sample.depth_ms["stage3"].double(), sample.mask_ms["stage3"]
    height, width = depth.shape
    v, u = torch.meshgrid(
        torch.arange(height, dtype=torch.float64), torch.arange(width, dtype=torch.float64), indexing="ij"
    )
    rays = torch.stack([u, v, torch.ones_like(u)], dim=-1) @ torch.linalg.inv(K).T  # K^-1 (u, v, 1)
    z = depth[mask]
    camera = torch.cat([z[:, None] * rays[mask], torch.ones_like(z)[:, None]], dim=-1)
    world = (camera @ torch.linalg.inv(E).T)[:, :3]  # X = E^-1 [z K^-1 (u, v, 1), 1]
    R, t = E[:3, :3], E[:3, 3]
    origin = -R.T @ t
    all_directions = rays.reshape(-1, 3) @ R  # R^T K^-1 (u, v, 1): camera z = 1, so t is the depth
    return world, z, origin, all_directions.reshape(height, width, 3)


@pytest.mark.parametrize("name", list(CONDITIONS))
def test_every_reference_pixel_lies_on_the_first_surface_along_its_ray(name):
    seen = set()
    for seed in (0, 3):
        sample = make_realistic_sample(seed, **SMALL, realism=CONDITIONS[name])
        mask = sample.mask_ms["stage3"]
        assert bool(mask.any())
        world, z, origin, directions = _reference_geometry(sample)
        primitives = sample.scene.primitives
        residuals = torch.stack([_surface_residual(p, world) for p in primitives])  # (N, P)
        best, which = residuals.min(dim=0)
        assert float((best / z).max()) < TOL
        seen |= {type(primitives[int(i)]).__name__ for i in which.unique()}
        # no primitive is hit in front of the recorded depth; where nothing was recorded, nothing is hit
        hits = torch.stack([p.intersect(origin, directions.reshape(-1, 3))[0] for p in primitives]).amin(dim=0)
        hits = hits.reshape(mask.shape)
        assert bool((hits[mask] >= z * (1 - TOL)).all())
        assert bool(torch.isinf(hits[~mask]).all())
    assert "Plane" in seen and len(seen) >= 2  # the background and at least one kind of object are tested


def test_all_views_surface_points_lie_on_the_scene():
    # `points` back-projects every view's depth, so source-view depths are checked too
    for seed, rigs in [(1, ("arc",)), (2, ("orbit",)), (4, ("line", "forward"))]:
        realism = dataclasses.replace(CONDITIONS["mixed"], rigs=rigs)
        sample = make_realistic_sample(
            seed, num_views=3, height=H, width=W, num_depth=8, realism=realism, with_points=True
        )
        assert sample.points.ndim == 2 and sample.points.shape[1] == 3
        assert sample.points.shape[0] > 2 * H * W  # most pixels of the 3 views
        points = sample.points.double()
        residuals = torch.stack([_surface_residual(p, points) for p in sample.scene.primitives]).amin(dim=0)
        scale = points.norm(dim=-1).clamp_min(1.0)
        assert float((residuals / scale).max()) < TOL


@pytest.mark.parametrize("name", ["mixed", "wide_baseline", "stereo"])
def test_stage_depth_follows_the_stride_convention(name):
    for seed in (0, 5):
        sample = make_realistic_sample(seed, **SMALL, realism=CONDITIONS[name])
        full, full_mask = sample.depth_ms["stage3"], sample.mask_ms["stage3"]
        assert sample.depth_ms["stage1"].shape == (H // 4, W // 4) and sample.depth_ms["stage2"].shape == (
            H // 2,
            W // 2,
        )
        assert torch.equal(sample.depth_ms["stage1"], full[::4, ::4])
        assert torch.equal(sample.depth_ms["stage2"], full[::2, ::2])
        assert torch.equal(sample.mask_ms["stage1"], full_mask[::4, ::4])
        assert torch.equal(sample.mask_ms["stage2"], full_mask[::2, ::2])
        assert list(sample.depth_ms) == list(STAGE_SCALES) == list(sample.mask_ms)
        assert bool((full[~full_mask] == 0).all()) and bool((full[full_mask] > 0).all())


def test_colour_effects_leave_the_geometry_unchanged():
    # low_light and noisy only change the per-view camera effects; the scene, rig and depth stay the same
    dark_noisy = dataclasses.replace(CONDITIONS["mixed"], low_light=1.0, noisy=1.0)
    clean = dataclasses.replace(CONDITIONS["mixed"], low_light=0.0, noisy=0.0)
    for seed in (0, 1):
        samples = {
            "clean": make_realistic_sample(seed, **SMALL, realism=clean),
            "dark_noisy": make_realistic_sample(seed, **SMALL, realism=dark_noisy),
            "low_light": make_realistic_sample(seed, **SMALL, realism=CONDITIONS["low_light"]),
            "noise": make_realistic_sample(seed, **SMALL, realism=CONDITIONS["noise"]),
        }
        base = samples["clean"]
        for other in samples.values():
            assert torch.equal(other.intrinsics, base.intrinsics) and torch.equal(other.extrinsics, base.extrinsics)
            assert _tensors_equal(other.depth_ms, base.depth_ms) and _tensors_equal(other.mask_ms, base.mask_ms)
        assert not torch.equal(samples["dark_noisy"].images, base.images)
        assert float(samples["low_light"].images.mean()) < float(base.images.mean())

        # noise: the high-frequency energy (difference to the right neighbour) grows
        def roughness(images):
            return float((images[..., 1:] - images[..., :-1]).abs().mean())

        assert roughness(samples["noise"].images) > roughness(base.images)


def test_sample_layout_and_depth_values():
    for seed in range(3):
        sample = make_realistic_sample(seed, num_views=3, height=H, width=W, num_depth=None)
        assert sample.images.shape == (3, 3, H, W) and sample.images.dtype == torch.float32
        assert bool(torch.isfinite(sample.images).all())
        assert float(sample.images.min()) >= 0.0 and float(sample.images.max()) <= 1.0
        assert sample.intrinsics.shape == (3, 3, 3) and sample.extrinsics.shape == (3, 4, 4)
        assert torch.equal(sample.extrinsics[0], torch.eye(4))
        assert sample.points.shape == (0, 3)
        values = sample.depth_values
        assert values.dtype == torch.float32 and values.shape[0] in PLANE_COUNTS
        steps = values.double().diff()
        torch.testing.assert_close(steps, steps[:1].expand_as(steps), rtol=1e-4, atol=0)
        # lo 3-20 % below the nearest visible depth, hi 3-25 % beyond the farthest (realistic.py docstring)
        depth = sample.depth_ms["stage3"][sample.mask_ms["stage3"]].double()
        lo, hi = float(values[0]), float(values[-1])
        assert 0.8 * float(depth.min()) * (1 - 1e-6) <= lo <= 0.97 * float(depth.min()) * (1 + 1e-6)
        assert 1.03 * float(depth.max()) * (1 - 1e-6) <= hi <= 1.25 * float(depth.max()) * (1 + 1e-6)
    assert make_realistic_sample(0, **SMALL).depth_values.shape == (8,)


# ------------------------------------------------------------------------------------------ determinism


def test_samples_are_bitwise_reproducible_from_the_seed():
    first = make_realistic_sample(11, **SMALL, with_points=True)
    patterns_module._cached_raster.cache_clear()  # the rasters are drawn again, not read from the cache
    again = make_realistic_sample(11, **SMALL, with_points=True)
    assert _samples_equal(first, again)
    other = make_realistic_sample(12, **SMALL, with_points=True)
    assert not torch.equal(first.images, other.images)
    assert not torch.equal(first.depth_ms["stage3"], other.depth_ms["stage3"])


def test_the_generator_does_not_edit_cached_rasters():
    calls = []
    original = cluttered_module.texture_raster

    def recording(source, index, split="train", size=192):
        calls.append((source, index, split, size))
        return original(source, index, split, size)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(cluttered_module, "texture_raster", recording)
        make_realistic_sample(21, **SMALL)
        make_realistic_sample(22, **SMALL, split="heldout")
    assert calls
    fresh = patterns_module._cached_raster.__wrapped__  # the uncached maker behind the lru cache
    stream = {"train": 0, "heldout": 1}
    for source, index, split, size in set(calls):
        assert torch.equal(
            patterns_module.texture_raster(source, index, split, size), fresh(source, stream[split], index, size)
        )


def test_dataset_items_depend_only_on_seed_and_index():
    kwargs = {"seed": 5, "num_views": 2, "height": H, "width": W, "num_depth": 8}
    first, second = RealisticMVSDataset(3, **kwargs), RealisticMVSDataset(3, **kwargs)
    forward = [first[i] for i in range(3)]
    backward = [second[i] for i in reversed(range(3))][::-1]
    for a, b in zip(forward, backward):
        assert _tensors_equal(a, b)
    assert not torch.equal(forward[0]["imgs"], forward[1]["imgs"])
    assert _tensors_equal(first[-1], forward[2])
    with pytest.raises(IndexError):
        first[3]
    # item i is make_realistic_sample(item_seed(seed, i)) with the dataset's settings
    direct = make_realistic_sample(item_seed(5, 1), **SMALL)
    sample = first.sample(1, with_points=False)
    assert _samples_equal(sample, direct)
    assert torch.equal(forward[1]["imgs"], direct.images)
    assert _tensors_equal(forward[1]["depth"], direct.depth_ms)
    # another dataset seed gives other scenes
    assert not torch.equal(RealisticMVSDataset(3, **{**kwargs, "seed": 6})[0]["imgs"], forward[0]["imgs"])


def test_mixed_shape_items_take_the_drawn_shape():
    dataset = RealisticMVSDataset(3, seed=2, num_views=3, height=96, width=128, num_depth=8, mixed_shapes=True)
    for i in range(3):
        views, height, width = realistic_shape(item_seed(2, i), 3, 96, 128)
        item = dataset[i]
        assert item["imgs"].shape == (views, 3, height, width)
        assert item["depth"]["stage1"].shape == (height // 4, width // 4)


@pytest.mark.parametrize(("num_views", "height", "width"), [(5, 160, 224), (3, 64, 96), (2, 32, 32), (4, 128, 64)])
def test_realistic_shape_is_deterministic_and_within_its_bounds(num_views, height, width):
    shapes = [realistic_shape(seed, num_views, height, width) for seed in range(200)]
    assert shapes == [realistic_shape(seed, num_views, height, width) for seed in range(200)]
    for views, h, w in shapes:
        assert 2 <= views <= num_views
        assert h % 32 == 0 and w % 32 == 0
        assert min(64, height) <= h <= height and w <= width
        assert w >= min(h, width)  # landscape unless capped by width
    assert {v for v, _, _ in shapes} == set(range(2, num_views + 1))
    if height > 64:
        assert len({h for _, h, _ in shapes}) > 1
    with pytest.raises(ValueError, match="num_views"):
        realistic_shape(0, 1, height, width)
    with pytest.raises(ValueError, match="height"):
        realistic_shape(0, num_views, height + 1, width)


# ------------------------------------------------------------------------------------- texture split


def _recorded_sources(monkeypatch, split: str, seeds) -> list[tuple[str, str]]:
    calls = []
    original = cluttered_module.texture_raster

    def recording(source, index, split="train", size=192):
        calls.append((source, split))
        return original(source, index, split, size)

    monkeypatch.setattr(cluttered_module, "texture_raster", recording)
    for seed in seeds:
        make_realistic_sample(seed, **SMALL, split=split)
    return calls


@pytest.mark.parametrize("split", ["train", "heldout"])
def test_samples_request_only_their_split_sources(monkeypatch, split):
    calls = _recorded_sources(monkeypatch, split, range(4))
    assert calls
    assert {s for _, s in calls} == {split}
    assert {source for source, _ in calls} <= set(TEXTURE_SOURCES[split])
    photos = {source for source, _ in calls if source.startswith("photo:")}
    assert photos  # photographs were drawn, so the split check above is not vacuous
    other = "heldout" if split == "train" else "train"
    assert not photos & set(TEXTURE_SOURCES[other])


def test_split_is_validated():
    with pytest.raises(ValueError, match="split"):
        make_realistic_sample(0, **SMALL, split="test")
    with pytest.raises(ValueError, match="split"):
        RealisticMVSDataset(2, split="val")


# ------------------------------------------------------------------------------ Realism and conditions


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"objects": (5, 3)}, "objects[1]"),
        ({"objects": (-1, 3)}, "objects[0]"),
        ({"objects": (2.0, 3)}, "objects[0]"),
        ({"shadows": -1}, "shadows"),
        ({"thin": 1.5}, "thin"),
        ({"textureless": -0.1}, "textureless"),
        ({"low_contrast": 2.0}, "low_contrast"),
        ({"flat_patches": -1.0}, "flat_patches"),
        ({"repetitive_patches": 1.1}, "repetitive_patches"),
        ({"specular": 1.5}, "specular"),
        ({"low_light": -0.2}, "low_light"),
        ({"noisy": 3.0}, "noisy"),
        ({"specular_strength": (0.7, 0.2)}, "specular_strength"),
        ({"baseline": (0.0, 0.2)}, "baseline"),
        ({"angle": (5.0,)}, "angle"),
        ({"far_background": (0.5, 2.0)}, "far_background"),
        ({"fov": (40.0, 170.0)}, "fov"),
        ({"fov": (-10.0, 60.0)}, "fov"),
        ({"distance": (800.0, 400.0)}, "distance"),
        ({"rigs": ()}, "rigs"),
        ({"rigs": ("stereo", "spiral")}, "rigs"),
    ],
)
def test_realism_rejects_bad_knobs(kwargs, name):
    with pytest.raises(ValueError, match=re.escape(name)):
        Realism(**kwargs)


def test_conditions_are_named_realism_settings():
    assert "mixed" in CONDITIONS and CONDITIONS["mixed"] == Realism()
    for name, realism in CONDITIONS.items():
        assert condition(name) is realism
        assert isinstance(realism, Realism)
        if name != "mixed":
            assert realism != CONDITIONS["mixed"]
    assert CONDITIONS["stereo"].rigs == ("stereo",)
    assert CONDITIONS["low_light"].low_light == 1.0 and CONDITIONS["noise"].noisy == 1.0
    with pytest.raises(ValueError, match="condition"):
        condition("foggy")
