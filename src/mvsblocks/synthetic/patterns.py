"""Raster patterns with the statistics of real photographs, and the split of texture sources.

Families (each a ``(3, S, S)`` float32 RGB raster in ``[0, 1]``, deterministic in its seed):

- ``dead_leaves``: occluding discs and rotated squares with a power-law size distribution
  (``p(r) ∝ r^-3``, scale-invariant like natural images) in a natural palette;
- ``gradient``: smooth colour ramps with faint low-frequency shading (nearly texture-less);
- ``stripes``: periodic bars or checks (repetitive patterns);
- ``text``: rows of dark glyph-like marks on paper;
- ``photo:<name>``: a crop of one of scikit-image's bundled photographs (:data:`PHOTOS`), which needs
  ``pip install scikit-image`` (the ``textures`` extra). Its stereo pair is never read.

:data:`TEXTURE_SOURCES` splits the sources into ``train`` and ``heldout``: the held-out photographs are
never used for training, and the procedural families draw their seeds from disjoint streams per split.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import torch
import torch.nn.functional as F

from mvsblocks.validation import check_choice, check_positive_int

__all__ = [
    "FAMILIES",
    "PHOTOS",
    "TEXTURE_SOURCES",
    "dead_leaves",
    "gradient_pattern",
    "natural_palette",
    "photo_raster",
    "stripe_pattern",
    "text_pattern",
    "texture_raster",
]

FAMILIES = ("dead_leaves", "gradient", "stripes", "text")
#: scikit-image's bundled colour or grey photographs used as textures, split into train and held-out.
PHOTOS = {
    "train": ("astronaut", "chelsea", "coffee", "brick", "grass", "camera", "coins", "moon", "text"),
    "heldout": ("rocket", "gravel", "page"),
}
#: ``split -> sources``; a source is a family name or ``photo:<name>``.
TEXTURE_SOURCES = {split: FAMILIES + tuple(f"photo:{n}" for n in names) for split, names in PHOTOS.items()}
_SPLIT_STREAM = {"train": 0, "heldout": 1}


def natural_palette(gen: torch.Generator, count: int) -> torch.Tensor:
    """``(count, 3)`` RGB colours with natural statistics: mostly desaturated, earthy, varied brightness."""
    hue = torch.rand(count, generator=gen) * 0.6 - 0.1  # reds, browns, yellows, greens, some blues
    hue = torch.where(torch.rand(count, generator=gen) < 0.2, torch.rand(count, generator=gen), hue).remainder(1.0)
    saturation = torch.rand(count, generator=gen).pow(2.0) * 0.8
    value = 0.15 + 0.8 * torch.rand(count, generator=gen).pow(0.8)
    return _hsv_to_rgb(hue, saturation, value)


def _hsv_to_rgb(hue: torch.Tensor, saturation: torch.Tensor, value: torch.Tensor) -> torch.Tensor:
    k = (torch.tensor([5.0, 3.0, 1.0]) + hue[:, None] * 6.0).remainder(6.0)
    ramp = torch.minimum(k, 4.0 - k).clamp(0.0, 1.0)
    return value[:, None] * (1.0 - saturation[:, None] * ramp)


def dead_leaves(gen: torch.Generator, size: int = 192, *, leaves: int = 700, min_radius: float = 2.5) -> torch.Tensor:
    """A dead-leaves raster ``(3, size, size)``: ``leaves`` occluding discs/squares, radii ``∝ r^-3``.

    Example:
        >>> dead_leaves(torch.Generator().manual_seed(0), 32, leaves=50).shape
        torch.Size([3, 32, 32])
    """
    check_positive_int(size, "size", 4)
    check_positive_int(leaves, "leaves")
    max_radius = size / 3.0
    # inverse CDF of p(r) ∝ r^-3 on [min_radius, max_radius]
    u = torch.rand(leaves, generator=gen, dtype=torch.float64)
    a, b = min_radius**-2, max_radius**-2
    radii = (a - u * (a - b)).pow(-0.5)
    centres = torch.rand(leaves, 2, generator=gen, dtype=torch.float64) * size
    colours = natural_palette(gen, leaves)
    square = torch.rand(leaves, generator=gen) < 0.35
    angles = torch.rand(leaves, generator=gen, dtype=torch.float64) * math.pi
    canvas = natural_palette(gen, 1)[0, :, None, None].expand(3, size, size).clone()
    coords = torch.arange(size, dtype=torch.float64) + 0.5
    for i in reversed(range(leaves)):  # painted back to front: leaf 0 ends on top
        r, (cx, cy) = float(radii[i]), centres[i].tolist()
        x0, x1 = max(int(cx - r), 0), min(int(cx + r) + 2, size)
        y0, y1 = max(int(cy - r), 0), min(int(cy + r) + 2, size)
        if x0 >= x1 or y0 >= y1:
            continue
        dx, dy = coords[x0:x1][None, :] - cx, coords[y0:y1][:, None] - cy
        if bool(square[i]):
            c, s = math.cos(float(angles[i])), math.sin(float(angles[i]))
            inside = torch.maximum((c * dx + s * dy).abs(), (c * dy - s * dx).abs()) <= r * 0.8
        else:
            inside = dx * dx + dy * dy <= r * r
        canvas[:, y0:y1, x0:x1][:, inside] = colours[i][:, None]
    return canvas


def gradient_pattern(gen: torch.Generator, size: int = 192) -> torch.Tensor:
    """Smooth colour ramps between two or three palette colours with faint low-frequency shading."""
    check_positive_int(size, "size", 4)
    colours = natural_palette(gen, 3)
    coords = (torch.arange(size, dtype=torch.float32) + 0.5) / size
    angle = float(torch.rand((), generator=gen)) * 2 * math.pi
    ramp = math.cos(angle) * coords[None, :] + math.sin(angle) * coords[:, None]
    ramp = (ramp - ramp.min()) / (ramp.max() - ramp.min()).clamp_min(1e-6)
    mix = ramp.pow(0.5 + 1.5 * float(torch.rand((), generator=gen)))
    image = colours[0][:, None, None] * (1 - mix) + colours[1][:, None, None] * mix
    blob = F.interpolate(torch.rand(1, 1, 4, 4, generator=gen), size=(size, size), mode="bicubic", align_corners=False)
    return (image * (0.9 + 0.2 * blob[0])).clamp(0.0, 1.0)


def stripe_pattern(gen: torch.Generator, size: int = 192) -> torch.Tensor:
    """Periodic bars (square or sine profile) or a checkerboard, a random period of 3-24 texels."""
    check_positive_int(size, "size", 4)
    colours = natural_palette(gen, 2)
    period = 3.0 + 21.0 * float(torch.rand((), generator=gen)) ** 1.5
    angle = float(torch.rand((), generator=gen)) * math.pi
    coords = torch.arange(size, dtype=torch.float32) + 0.5
    along = math.cos(angle) * coords[None, :] + math.sin(angle) * coords[:, None]
    phase = torch.sin(2 * math.pi * along / period)
    kind = float(torch.rand((), generator=gen))
    if kind < 0.4:
        mix = (phase > 0).float()
    elif kind < 0.7:
        mix = 0.5 + 0.5 * phase
    else:
        across = -math.sin(angle) * coords[None, :] + math.cos(angle) * coords[:, None]
        mix = ((phase > 0) ^ (torch.sin(2 * math.pi * across / period) > 0)).float()
    return colours[0][:, None, None] * (1 - mix) + colours[1][:, None, None] * mix


def text_pattern(gen: torch.Generator, size: int = 192) -> torch.Tensor:
    """Rows of dark 3×5-cell glyphs (random strokes) with word gaps on a light paper colour."""
    check_positive_int(size, "size", 4)
    paper = 0.75 + 0.25 * torch.rand(3, generator=gen)
    ink = 0.35 * torch.rand(3, generator=gen)
    cell = 1 + int(torch.randint(1, 3, (), generator=gen))
    glyph_h, glyph_w = 5 * cell, 3 * cell
    mask = torch.zeros(size, size, dtype=torch.bool)
    for top in range(cell, size - glyph_h, glyph_h + 3 * cell):
        left = cell
        while left + glyph_w < size:
            if float(torch.rand((), generator=gen)) < 0.18:  # a word gap
                left += glyph_w + cell
                continue
            bits = torch.rand(5, 3, generator=gen) < 0.45
            block = bits.repeat_interleave(cell, 0).repeat_interleave(cell, 1)
            mask[top : top + glyph_h, left : left + glyph_w] |= block
            left += glyph_w + cell
    return torch.where(mask[None], ink[:, None, None], paper[:, None, None])


@functools.lru_cache(maxsize=16)
def _photo(name: str) -> torch.Tensor:
    try:
        from skimage import data as skdata
    except ImportError as error:  # pragma: no cover - depends on the environment
        raise ImportError(
            "photo textures need scikit-image: pip install 'mvsblocks[textures]' (or scikit-image)"
        ) from error
    array = np.asarray(getattr(skdata, name)(), dtype=np.float32)
    array = array / (255.0 if array.max() > 1.5 else 1.0)
    if array.ndim == 2:
        array = np.repeat(array[..., None], 3, axis=-1)
    return torch.from_numpy(np.ascontiguousarray(array[..., :3])).permute(2, 0, 1).contiguous()


def photo_raster(name: str, gen: torch.Generator, size: int = 192) -> torch.Tensor:
    """A random crop of photograph ``name`` (one of :data:`PHOTOS`), resized to ``(3, size, size)``."""
    check_choice(name, "name", PHOTOS["train"] + PHOTOS["heldout"])
    check_positive_int(size, "size", 4)
    photo = _photo(name)
    height, width = photo.shape[-2:]
    side = int(min(height, width) * (0.35 + 0.65 * float(torch.rand((), generator=gen))))
    top = int(torch.randint(0, height - side + 1, (), generator=gen))
    left = int(torch.randint(0, width - side + 1, (), generator=gen))
    crop = photo[None, :, top : top + side, left : left + side]
    return F.interpolate(crop, size=(size, size), mode="area")[0].clamp(0.0, 1.0)


@functools.lru_cache(maxsize=1300)  # every raster the generator draws (~0.45 MiB each)
def _cached_raster(source: str, stream: int, index: int, size: int) -> torch.Tensor:
    gen = torch.Generator().manual_seed(1_000_003 * index + 7919 * stream + len(source) * 131 + 17)
    if source.startswith("photo:"):
        return photo_raster(source.split(":", 1)[1], gen, size)
    makers = {
        "dead_leaves": dead_leaves,
        "gradient": gradient_pattern,
        "stripes": stripe_pattern,
        "text": text_pattern,
    }
    return makers[source](gen, size)


def texture_raster(source: str, index: int, split: str = "train", size: int = 192) -> torch.Tensor:
    """A copy of raster ``index`` of texture ``source`` in ``split``, ``(3, size, size)``, cached per process.

    Args:
        source: one of ``TEXTURE_SOURCES[split]``.
        index: which raster of the source (a seed).
        split: ``"train"`` or ``"heldout"``; held-out photographs are refused in ``"train"`` and
            the procedural families draw disjoint seeds per split.
        size: raster side.

    Example:
        >>> texture_raster("stripes", 3).shape
        torch.Size([3, 192, 192])
    """
    check_choice(split, "split", tuple(TEXTURE_SOURCES))
    check_choice(source, "source", TEXTURE_SOURCES[split])
    check_positive_int(size, "size", 4)
    return _cached_raster(source, _SPLIT_STREAM[split], int(index), int(size)).clone()
