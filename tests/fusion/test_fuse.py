"""fuse_depth_maps on analytic scenes: exact depth reproduces the surface, inconsistencies are filtered."""

from __future__ import annotations

import weakref

import pytest
import torch

from mvsblocks.fusion import FusionConfig, FusionView, fuse_depth_maps, fuse_view
from tests.fusion._scenes import INTERVAL, all_pairs, kept_pixels, rig_views, surface_distance


@pytest.fixture(scope="module")
def views():
    return rig_views()


def test_exact_depth_reproduces_the_surface(views):
    cloud = fuse_depth_maps(views, all_pairs(len(views)))
    distance = surface_distance(cloud.points)
    assert cloud.points.dtype == torch.float32 and cloud.colors.dtype == torch.uint8 and cloud.normals is None
    assert float(distance.mean()) < 0.01 * INTERVAL
    assert float((distance < 0.05 * INTERVAL).double().mean()) > 0.98
    # the rest sit on silhouettes, where the bilinear source depth blends fore- and background; the
    # definition bounds them: every averaged depth is within depth_threshold of the exact reference depth
    assert float(distance.max()) < 0.01 * 770.0
    pixels = sum(int((v.depth > 0).sum()) for v in views)
    assert cloud.points.shape[0] > 0.7 * pixels  # most pixels are seen consistently by >= 3 of 4 sources


def test_colours_come_from_the_reference_image(views):
    part = fuse_view(0, views, all_pairs(len(views)), FusionConfig(min_views=0))
    expected = (views[0].image.permute(1, 2, 0).reshape(-1, 3) * 255).round().to(torch.uint8)
    assert part.colors.equal(expected)  # every pixel hits the scene, kept in row-major order


def test_a_patch_made_inconsistent_is_filtered_out(views):
    broken = list(views)
    depth = views[0].depth.clone()
    depth[20:60, 40:80] *= 1.1
    broken[0] = views[0]._replace(depth=depth)
    pairs = all_pairs(len(views))
    kept = kept_pixels(fuse_view(0, broken, pairs).points, views[0])
    clean = kept_pixels(fuse_view(0, views, pairs).points, views[0])
    assert not kept[20:60, 40:80].any() and clean[20:60, 40:80].float().mean() > 0.9
    outside = torch.ones_like(kept)
    outside[18:62, 38:82] = False  # the patch's border may blend into its neighbours' bilinear reads
    assert kept[outside].equal(clean[outside])
    cloud = fuse_depth_maps(broken, pairs)
    assert float(surface_distance(cloud.points).max()) < 0.01 * 770.0  # no point of the patch (+10 %) survives


def test_random_noise_on_one_view_is_filtered_out(views):
    noisy = list(views)
    gen = torch.Generator().manual_seed(0)
    noise = 1 + 0.05 * torch.randn(views[2].depth.shape, generator=gen)
    noisy[2] = views[2]._replace(depth=views[2].depth * noise)
    pairs = all_pairs(len(views))
    part = fuse_view(2, noisy, pairs)
    assert part.points.shape[0] < 0.25 * fuse_view(2, views, pairs).points.shape[0]
    assert float(surface_distance(part.points).max()) < 0.01 * 770.0


def test_low_confidence_and_missing_depth_are_dropped(views):
    pairs = all_pairs(len(views))
    clean = kept_pixels(fuse_view(1, views, pairs).points, views[1])
    confidence = torch.full_like(views[1].confidence, 0.81)
    confidence[:, :32] = 0.8  # not > 0.8
    depth = views[1].depth.clone()
    depth[:8] = float("nan")
    depth[8:16] = 0.0
    changed = list(views)
    changed[1] = views[1]._replace(depth=depth, confidence=confidence)
    part = fuse_view(1, changed, pairs)
    assert bool(torch.isfinite(part.points).all())
    kept = kept_pixels(part.points, views[1])
    assert not kept[:16].any() and not kept[:, :32].any()
    assert kept[16:, 32:].equal(clean[16:, 32:])  # only this view's own pixels are dropped


def test_everything_filtered_gives_an_empty_cloud(views):
    dark = [v._replace(confidence=torch.zeros_like(v.confidence)) for v in views]
    cloud = fuse_depth_maps(dark, all_pairs(len(views)), FusionConfig(normals=True))
    assert cloud.points.shape == (0, 3) and cloud.colors.shape == (0, 3) and cloud.normals.shape == (0, 3)
    assert cloud.points.dtype == torch.float32 and cloud.colors.dtype == torch.uint8
    empty = fuse_depth_maps([], [])
    assert empty.points.shape == (0, 3) and empty.normals is None


def test_too_few_sources_keep_nothing(views):
    pairs = [[1, 2], [0, 2], [0, 1], [0], []]
    cloud = fuse_depth_maps(views, pairs, FusionConfig(min_views=3))
    assert cloud.points.shape[0] == 0
    assert fuse_depth_maps(views, pairs, FusionConfig(max_sources=1, min_views=1)).points.shape[0] > 0


class LazyViews:
    """A sequence that builds each view on access and records how many views are alive then."""

    def __init__(self, views):
        self.views, self.loads, self.alive, self.max_alive = views, [], set(), 0

    def __len__(self):
        return len(self.views)

    def __getitem__(self, index):
        self.max_alive = max(self.max_alive, len(self.alive))
        self.loads.append(index)
        view = FusionView(*(t.clone() for t in self.views[index]))
        key = len(self.loads)
        self.alive.add(key)
        weakref.finalize(view.depth, self.alive.discard, key)
        return view


def test_views_are_streamed_one_reference_and_one_source_at_a_time(views):
    lazy = LazyViews(views)
    pairs = [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2], [0, 1, 2]]
    fused = fuse_depth_maps(lazy, pairs)
    assert fused.points.equal(fuse_depth_maps(views, pairs).points)
    assert len(lazy.loads) == len(views) + sum(map(len, pairs))  # each reference once, each source once
    assert lazy.max_alive <= 1  # when a view is loaded, only the current reference is still held


def test_progress_wraps_the_loop_over_views(views):
    calls = []

    def progress(iterable, **kwargs):
        calls.append(kwargs)
        return iterable

    fuse_depth_maps(views[:3], all_pairs(3), FusionConfig(min_views=2), progress=progress)
    assert calls == [{"desc": "fusion", "unit": "view"}]


def test_fused_plane_normals_face_the_camera():
    views = rig_views()
    cloud = fuse_depth_maps(views, all_pairs(len(views)), FusionConfig(normals=True))
    assert cloud.normals.shape == cloud.points.shape and cloud.normals.dtype == torch.float32
    assert torch.allclose(cloud.normals.norm(dim=-1), torch.ones(len(cloud.points)), atol=1e-5)
    on_plane = (cloud.points[:, 2] - 120.0).abs() < 0.1
    alignment = cloud.normals[on_plane] @ torch.tensor([0.0, 0.0, -1.0])
    assert float(alignment.median()) > 0.9999 and float((alignment > 0.999).float().mean()) > 0.9


@pytest.mark.parametrize(
    ("pairs", "match"),
    [
        ([[1]], "one source list per view"),
        ([[1], [1]], r"pairs\[1\]"),
        ([[1], [2]], r"pairs\[1\]"),
        ([[1, 1], [0]], r"pairs\[0\]"),
    ],
)
def test_bad_pairs_are_refused(views, pairs, match):
    with pytest.raises(ValueError, match=match):
        fuse_depth_maps(views[:2], pairs)


def test_bad_views_and_configs_are_refused(views):
    bad = [views[0], views[1]._replace(confidence=torch.ones(3, 3))]
    with pytest.raises(ValueError, match=r"views\[1\]\.confidence` must have shape \(96, 128\)"):
        fuse_depth_maps(bad, [[1], [0]])
    with pytest.raises(TypeError, match=r"views\[0\]"):
        fuse_depth_maps([object()], [[]])
    with pytest.raises(TypeError, match="config"):
        fuse_depth_maps(views, all_pairs(5), config={"min_views": 2})
    for field, value in [("min_views", -1), ("depth_threshold", float("nan")), ("max_sources", 0)]:
        with pytest.raises(ValueError, match=field):
            FusionConfig(**{field: value})
