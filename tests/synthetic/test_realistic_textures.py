"""Raster textures and texture sources of the realistic generator, against naive references and the split.

Oracles: a naive mirror-tiled bilinear sampler and naive block-mean mip levels written here in plain Python;
exact values at texel centres of power-of-two rasters; the train/held-out lists as documented.
"""

from __future__ import annotations

import math

import pytest
import torch

from mvsblocks.synthetic import (
    FAMILIES,
    PHOTOS,
    TEXTURE_SOURCES,
    RasterTexture,
    dead_leaves,
    gradient_pattern,
    mip_pyramid,
    photo_raster,
    stripe_pattern,
    texel_for_footprint,
    text_pattern,
    texture_raster,
)
from mvsblocks.synthetic import patterns as patterns_module

pytestmark = pytest.mark.usefixtures("one_thread")

MAKERS = {"dead_leaves": dead_leaves, "gradient": gradient_pattern, "stripes": stripe_pattern, "text": text_pattern}


def _gen(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def _random_image(h: int, w: int, seed: int = 0) -> torch.Tensor:
    return torch.rand(3, h, w, generator=_gen(seed))


# ----------------------------------------------------------------------------------------- naive references


def _naive_block_mean(image: torch.Tensor, block: int) -> torch.Tensor:
    """Mean of every ``block × block`` tile (floor of the size), by explicit loops."""
    _, h, w = image.shape
    out = torch.empty(3, h // block, w // block, dtype=torch.float64)
    for i in range(h // block):
        for j in range(w // block):
            tile = image[:, i * block : (i + 1) * block, j * block : (j + 1) * block].double()
            out[:, i, j] = tile.reshape(3, -1).mean(dim=1)
    return out


def _naive_mirror(coord: float, size: int) -> float:
    """Fold a texel coordinate into ``[0, size]``: the raster, then its mirror image, repeated."""
    period = coord - 2 * size * math.floor(coord / (2 * size))
    return 2 * size - period if period > size else period


def _naive_bilinear(level: torch.Tensor, x: float, y: float) -> list[float]:
    """Bilinear read of ``level (3, h, w)`` at pixel coordinates ``(x, y)`` (centres at integers), clamped."""
    _, h, w = level.shape
    x, y = min(max(x, 0.0), w - 1.0), min(max(y, 0.0), h - 1.0)
    x0, y0 = min(math.floor(x), w - 1), min(math.floor(y), h - 1)
    x1, y1 = min(x0 + 1, w - 1), min(y0 + 1, h - 1)
    fx, fy = x - x0, y - y0
    out = []
    for c in range(3):
        top = (1 - fx) * float(level[c, y0, x0]) + fx * float(level[c, y0, x1])
        bottom = (1 - fx) * float(level[c, y1, x0]) + fx * float(level[c, y1, x1])
        out.append((1 - fy) * top + fy * bottom)
    return out


def _naive_sample(image: torch.Tensor, u: float, v: float, block: int = 1) -> list[float]:
    """The raster (mirror tiled) at unfolded texel coordinates ``(u, v)``, read at the mip level of ``block``."""
    _, h, w = image.shape
    level = _naive_block_mean(image, block) if block > 1 else image.double()
    return _naive_bilinear(level, _naive_mirror(u, w) / block - 0.5, _naive_mirror(v, h) / block - 0.5)


def _points(uv: list[tuple[float, float]], texel: float = 1.0, z: float = 0.0) -> torch.Tensor:
    return torch.tensor([[u * texel, v * texel, z] for u, v in uv], dtype=torch.float64)


# ------------------------------------------------------------------------------------------- mip pyramid


@pytest.mark.parametrize(("h", "w"), [(16, 32), (24, 40), (18, 36)])
def test_mip_levels_are_naive_block_means(h, w):
    image = _random_image(h, w)
    levels = mip_pyramid(image)
    assert levels[0].equal(image)
    for k, level in enumerate(levels):
        torch.testing.assert_close(level.double(), _naive_block_mean(image, 2**k), rtol=0, atol=1e-6)
    # it stops at the last level whose smaller side is still >= min_size (4)
    assert min(levels[-1].shape[-2:]) >= 4 and min(levels[-1].shape[-2:]) < 8


# ------------------------------------------------------------------------------------------ raster reads


def test_texel_centres_read_the_texel_exactly():
    image = _random_image(8, 16)
    tex = RasterTexture(image, origin=(0.0, 0.0, 0.0), texel=1.0)
    uv = [(j + 0.5, i + 0.5) for i in range(8) for j in range(16)]
    rgb = tex(_points(uv, z=123.0))  # planar: the third coordinate is ignored
    expected = torch.stack([image[:, i, j] for i in range(8) for j in range(16)])
    assert torch.equal(rgb, expected)


def test_texel_size_origin_and_frame_map_world_to_texels():
    # a rotated, shifted frame with texel 2.5: the point origin + R @ (texel * (j + .5, i + .5, anything))
    image = _random_image(8, 16, seed=1)
    angle = 0.7
    R = torch.tensor(
        [[math.cos(angle), -math.sin(angle), 0.0], [math.sin(angle), math.cos(angle), 0.0], [0.0, 0.0, 1.0]],
        dtype=torch.float64,
    )
    origin = torch.tensor([10.0, -4.0, 300.0], dtype=torch.float64)
    tex = RasterTexture(image, origin=origin, rotation=R, texel=2.5)
    local = torch.tensor([[2.5 * 3.5, 2.5 * 5.5, 7.0], [2.5 * 12.5, 2.5 * 0.5, -1.0]], dtype=torch.float64)
    rgb = tex(origin + local @ R.T)
    torch.testing.assert_close(rgb, torch.stack([image[:, 5, 3], image[:, 0, 12]]), rtol=0, atol=1e-6)


def test_bilinear_midpoint_is_the_mean_of_two_texels():
    image = _random_image(8, 16, seed=2)
    tex = RasterTexture(image, origin=(0.0, 0.0, 0.0))
    # halfway between the centres of texels (i, j) and (i, j + 1), and of (i, j) and (i + 1, j)
    rgb_u = tex(_points([(j + 1.0, 3.5) for j in range(15)]))
    rgb_v = tex(_points([(4.5, i + 1.0) for i in range(7)]))
    expected_u = torch.stack([(image[:, 3, j] + image[:, 3, j + 1]) / 2 for j in range(15)])
    expected_v = torch.stack([(image[:, i, 4] + image[:, i + 1, 4]) / 2 for i in range(7)])
    torch.testing.assert_close(rgb_u, expected_u, rtol=0, atol=1e-6)
    torch.testing.assert_close(rgb_v, expected_v, rtol=0, atol=1e-6)


def test_mirror_tiling_is_continuous_and_periodic():
    h, w = 8, 16
    image = _random_image(h, w, seed=3)
    tex = RasterTexture(image, origin=(0.0, 0.0, 0.0))
    eps = 1e-3
    for u_border, v in [(w, 2.3), (0.0, 5.1), (3 * w, 6.7)]:
        inside, outside = tex(_points([(u_border - eps, v), (u_border + eps, v)]))
        torch.testing.assert_close(inside, outside, rtol=0, atol=1e-5)
    for v_border in (h, 0.0):
        inside, outside = tex(_points([(7.3, v_border - eps), (7.3, v_border + eps)]))
        torch.testing.assert_close(inside, outside, rtol=0, atol=1e-5)
    gen = _gen(4)
    uv = [(float(a), float(b)) for a, b in torch.rand(40, 2, generator=gen).double() * torch.tensor([w, h]) * 3]
    base = tex(_points(uv))
    for shift_u, shift_v in [(2 * w, 0), (0, 2 * h), (-2 * w, 4 * h)]:
        torch.testing.assert_close(tex(_points([(u + shift_u, v + shift_v) for u, v in uv])), base, rtol=0, atol=1e-5)
    # beyond the border the raster is mirrored: texel centre w + k + 0.5 reads texel w - 1 - k
    mirrored = tex(_points([(w + k + 0.5, 2.5) for k in range(w)]))
    assert torch.equal(mirrored, image[:, 2].flip(-1).T)


def test_planar_reads_match_the_naive_sampler_anywhere():
    image = _random_image(8, 16, seed=5)
    tex = RasterTexture(image, origin=(0.0, 0.0, 0.0), texel=1.0)
    gen = _gen(6)
    uv = [(float(a), float(b)) for a, b in (torch.rand(60, 2, generator=gen).double() * 80 - 40)]
    expected = torch.tensor([_naive_sample(image, u, v) for u, v in uv], dtype=torch.float64)
    torch.testing.assert_close(tex(_points(uv)).double(), expected, rtol=0, atol=1e-5)


def _footprint(size: float, count: int) -> torch.Tensor:
    """Footprints ``(count, 2, 3)`` whose largest step is ``size`` world units."""
    fp = torch.zeros(count, 2, 3, dtype=torch.float64)
    fp[:, 0, 0] = size
    fp[:, 1, 1] = size / 2
    return fp


def test_huge_footprint_reads_the_raster_mean():
    # a period-2 checkerboard: every 2x2 block mean is the raster mean, so every mip level >= 1 is flat
    colours = torch.tensor([[0.9, 0.1, 0.4], [0.2, 0.7, 0.6]])
    checker = (torch.arange(16)[None, :] + torch.arange(16)[:, None]) % 2
    image = colours[checker].permute(2, 0, 1).contiguous()
    tex = RasterTexture(image, origin=(0.0, 0.0, 0.0))
    gen = _gen(7)
    points = torch.rand(30, 3, generator=gen, dtype=torch.float64) * 100 - 50
    rgb = tex(points, _footprint(1e6, 30))
    torch.testing.assert_close(rgb, image.mean(dim=(1, 2)).expand(30, 3), rtol=0, atol=1e-6)
    # without a footprint the same points read the checkerboard itself (not its mean)
    assert float((tex(points) - image.mean(dim=(1, 2))).abs().max()) > 0.1


def test_footprint_reads_blend_the_two_nearest_mip_levels():
    # trilinear mip-mapping against the naive sampler: level = log2(|footprint| * 2 sigma / texel)
    image = _random_image(32, 32, seed=8)
    texel, sigma = 0.5, 0.5
    tex = RasterTexture(image, origin=(0.0, 0.0, 0.0), texel=texel, sigma=sigma)
    gen = _gen(9)
    uv = [(float(a), float(b)) for a, b in (torch.rand(12, 2, generator=gen).double() * 90 - 30)]
    levels = len(mip_pyramid(image))
    for level in (0.0, 0.5, 1.0, 1.25, 2.0, 2.8, levels - 1.0, levels + 3.0):
        size = 2.0**level * texel / (2 * sigma)
        rgb = tex(_points(uv, texel=texel), _footprint(size, len(uv))).double()
        clamped = min(level, levels - 1.0)
        low = math.floor(clamped)
        frac = clamped - low
        expected = []
        for u, v in uv:
            lower = _naive_sample(image, u, v, 2**low)
            upper = _naive_sample(image, u, v, 2 ** min(low + 1, levels - 1))
            expected.append([(1 - frac) * a + frac * b for a, b in zip(lower, upper)])
        torch.testing.assert_close(rgb, torch.tensor(expected, dtype=torch.float64), rtol=0, atol=2e-5)


def test_box_projection_picks_the_face_of_largest_relative_coordinate():
    image = _random_image(16, 16, seed=10)
    half = torch.tensor([1.0, 2.0, 4.0], dtype=torch.float64)
    centre = torch.tensor([5.0, -3.0, 200.0], dtype=torch.float64)
    texel = 0.25
    box = RasterTexture(image, origin=centre, texel=texel, half_extents=half)
    # on the +x face (|x|/hx = 1 > 0.95 = |y|/hy, 0.975 = |z|/hz) although |z| is the largest coordinate
    local = torch.tensor([[1.0, 1.9, 3.9], [-1.0, 0.3, -2.0], [1.0, -1.7, 0.4]], dtype=torch.float64)
    rgb = box(centre + local).double()
    expected = torch.tensor([_naive_sample(image, y / texel, z / texel) for _, y, z in local.tolist()])
    torch.testing.assert_close(rgb, expected.double(), rtol=0, atol=1e-5)
    # the y faces use axes (x, z), the z faces (x, y): one step along an in-face axis moves one coordinate
    step = 0.3
    for point, along in [((0.2, 2.0, 1.0), (0, 2)), ((0.2, -2.0, 1.0), (0, 2)), ((0.4, -0.5, 4.0), (0, 1))]:
        base = centre + torch.tensor(point, dtype=torch.float64)
        uv0 = box.texel_coordinates(base[None])[0]
        for k, axis in enumerate(along):
            moved = base.clone()
            moved[axis] += step
            delta = box.texel_coordinates(moved[None])[0] - uv0
            expected_delta = torch.zeros(2, dtype=torch.float64)
            expected_delta[k] = step / texel
            torch.testing.assert_close(delta, expected_delta, rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"texel": 0.0}, "texel"),
        ({"texel": -1.0}, "texel"),
        ({"sigma": 0.0}, "sigma"),
        ({"half_extents": (1.0, 0.0, 1.0)}, "half_extents"),
        ({"rotation": torch.tensor([[1.0, 0, 0], [0, 2.0, 0], [0, 0, 1.0]])}, "rotation"),
        ({"image": torch.rand(4, 8, 8)}, "image"),
        ({"image": torch.full((3, 8, 8), float("nan"))}, "image"),
    ],
)
def test_raster_texture_rejects_bad_arguments(kwargs, name):
    args = {"image": torch.rand(3, 8, 8), "origin": (0.0, 0.0, 0.0), **kwargs}
    with pytest.raises(ValueError, match=name):
        RasterTexture(**args)


def test_texel_for_footprint():
    assert texel_for_footprint(500.0, 100.0, 2.0) == pytest.approx(10.0)
    for bad in [(0.0, 100.0, 1.0), (500.0, -1.0, 1.0), (500.0, 100.0, 0.0), (math.inf, 100.0, 1.0)]:
        with pytest.raises(ValueError):
            texel_for_footprint(*bad)


# ------------------------------------------------------------------------------------------ the patterns


@pytest.mark.parametrize("family", FAMILIES)
def test_pattern_families_are_deterministic_rasters_in_range(family):
    make = MAKERS[family]
    first, again, other = make(_gen(3), 32), make(_gen(3), 32), make(_gen(4), 32)
    assert first.shape == (3, 32, 32) and first.dtype == torch.float32
    assert bool(torch.isfinite(first).all()) and float(first.min()) >= 0.0 and float(first.max()) <= 1.0
    assert torch.equal(first, again)
    assert not torch.equal(first, other)


def test_photo_crops_are_deterministic_rasters_in_range():
    first, again = photo_raster("chelsea", _gen(0), 24), photo_raster("chelsea", _gen(0), 24)
    other = photo_raster("chelsea", _gen(1), 24)
    assert first.shape == (3, 24, 24) and first.dtype == torch.float32
    assert float(first.min()) >= 0.0 and float(first.max()) <= 1.0
    assert torch.equal(first, again) and not torch.equal(first, other)


def test_texture_raster_is_deterministic_and_the_cache_returns_fresh_content():
    fresh = patterns_module._cached_raster.__wrapped__  # the uncached maker behind the lru cache
    for source in TEXTURE_SOURCES["train"][:5]:
        cached = texture_raster(source, 3, "train", 32)
        assert cached.shape == (3, 32, 32)
        assert torch.equal(cached, texture_raster(source, 3, "train", 32))
        assert torch.equal(cached, fresh(source, 0, 3, 32))
        assert not torch.equal(cached, texture_raster(source, 4, "train", 32))


def test_callers_cannot_corrupt_the_texture_cache():
    # a key no other test or the generator uses, so a failure here cannot leak into other tests
    source, index, size = "stripes", 98765, 20
    pristine = patterns_module._cached_raster.__wrapped__(source, 0, index, size)
    texture_raster(source, index, "train", size).mul_(0.0)  # a caller editing its raster in place
    assert torch.equal(texture_raster(source, index, "train", size), pristine)


# ------------------------------------------------------------------------------------------- the split


def test_photo_lists_are_disjoint_and_hold_no_stereo_pair():
    train, heldout = set(PHOTOS["train"]), set(PHOTOS["heldout"])
    assert train and heldout and not train & heldout
    assert not {s for s in TEXTURE_SOURCES["train"] if s.startswith("photo:")} & set(TEXTURE_SOURCES["heldout"])
    # only single photographs: every name is one of scikit-image's single still images (no image pair)
    stills = {"astronaut", "chelsea", "coffee", "brick", "grass", "camera", "coins", "moon", "text", "rocket"}
    assert train | heldout <= stills | {"gravel", "page"}
    for name in (*TEXTURE_SOURCES["train"], *TEXTURE_SOURCES["heldout"]):
        assert "stereo" not in name and "_left" not in name and "_right" not in name
    with pytest.raises(ValueError, match="name"):
        photo_raster("not_a_photo", _gen(0), 16)  # a name outside PHOTOS is refused before any file is read
    # the procedural families exist in both splits; the photos each in one
    for split in ("train", "heldout"):
        assert set(FAMILIES) <= set(TEXTURE_SOURCES[split])
        assert {s for s in TEXTURE_SOURCES[split] if s.startswith("photo:")} == {f"photo:{n}" for n in PHOTOS[split]}


def test_train_and_heldout_photos_are_different_pictures():
    photo = patterns_module._photo
    for a in PHOTOS["train"]:
        for b in PHOTOS["heldout"]:
            pa, pb = photo(a), photo(b)
            assert pa.shape != pb.shape or not torch.allclose(pa, pb, atol=0.05)


@pytest.mark.parametrize(("split", "other"), [("train", "heldout"), ("heldout", "train")])
def test_texture_raster_refuses_a_photo_of_the_other_split(split, other):
    for name in PHOTOS[other]:
        with pytest.raises(ValueError, match="source"):
            texture_raster(f"photo:{name}", 0, split, 16)
    assert texture_raster(f"photo:{PHOTOS[split][0]}", 0, split, 16).shape == (3, 16, 16)
    with pytest.raises(ValueError, match="split"):
        texture_raster("stripes", 0, "test", 16)


def test_procedural_families_draw_disjoint_rasters_per_split():
    for family in FAMILIES:
        train = [texture_raster(family, i, "train", 16) for i in range(4)]
        heldout = [texture_raster(family, i, "heldout", 16) for i in range(4)]
        for a in train:
            for b in heldout:
                assert not torch.equal(a, b), family
