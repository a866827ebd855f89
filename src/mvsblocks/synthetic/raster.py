"""Raster (image) textures attached to surfaces in world coordinates, mip-mapped at each pixel's footprint.

A :class:`RasterTexture` maps a world point to texture coordinates by a fixed projection, so every view
of a surface point reads the same texel and multi-view consistency (hence exact depth) is kept:

- planar: the point's coordinates along the first two axes of a texture frame;
- box (``half_extents`` given): each point uses the face of its frame's box it is closest to (the axis
  where ``|local| / half_extents`` is largest) and the other two axes, so box faces and spheres are
  covered without stretching (a cube map).

Texture coordinates beyond the raster mirror-tile it (a continuous fold). With a ``footprint`` (the world
displacement per pixel step, see :mod:`~mvsblocks.synthetic.textures`) the raster is read from a
box-filtered mip pyramid at the level of the footprint's size, blended between the two nearest levels
(trilinear mip-mapping), i.e. minified textures are anti-aliased.

Convention:
    ``image (3, h, w)`` float32 RGB in ``[0, 1]``; ``texel`` is the world size of one texel (scene units);
    points ``(..., 3)`` world coordinates; the result is RGB ``(..., 3)`` float32.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import torch
import torch.nn.functional as F

from mvsblocks.synthetic.primitives import Vector, as_vector
from mvsblocks.validation import check_shape

__all__ = ["RasterTexture", "mip_pyramid", "texel_for_footprint"]

_FACE_AXES = ((1, 2), (0, 2), (0, 1))  # in-face axes of the faces normal to local x, y, z
_FACE_SHIFT = (0.0, 0.37, 0.71)  # per-face shift (in raster widths) so opposite faces differ


def mip_pyramid(image: torch.Tensor, min_size: int = 4) -> list[torch.Tensor]:
    """``[image, 2×2-mean of it, ...]`` down to a side of at least ``min_size``; each ``(3, h_k, w_k)``.

    Example:
        >>> [tuple(level.shape) for level in mip_pyramid(torch.rand(3, 16, 32))]
        [(3, 16, 32), (3, 8, 16), (3, 4, 8)]
    """
    check_shape(image, "image", ["3", "h", "w"])
    levels = [image.to(torch.float32)]
    while min(levels[-1].shape[-2:]) >= 2 * min_size:
        levels.append(F.avg_pool2d(levels[-1][None], 2)[0])
    return levels


def _mirror(coord: torch.Tensor, size: int) -> torch.Tensor:
    """Fold texel coordinates into ``[0, size]`` by mirror tiling (continuous at the fold)."""
    period = coord.remainder(2.0 * size)
    return torch.where(period > size, 2.0 * size - period, period)


@dataclass(frozen=True, eq=False)
class RasterTexture:
    """An RGB raster mapped onto surfaces by a planar or per-face box projection (see the module docstring).

    Args:
        image: ``(3, h, w)`` RGB in ``[0, 1]``.
        origin: ``(3,)`` world point of texel coordinate ``(0, 0)`` (the box centre for box projections).
        rotation: ``(3, 3)`` texture frame → world rotation (columns are the frame axes); identity if ``None``.
        texel: world size of one texel (scene units, > 0).
        half_extents: ``(3,)`` box half sizes for the per-face projection; ``None`` projects onto the
            frame's first two axes.
        sigma: pixel-filter size in pixels when a footprint is given (the mip level is that of
            ``2 sigma`` footprints).

    Example:
        >>> tex = RasterTexture(torch.rand(3, 32, 32), origin=(0, 0, 0), texel=0.5)
        >>> rgb = tex(torch.rand(10, 3) * 20)
        >>> rgb.shape, bool(((rgb >= 0) & (rgb <= 1)).all())
        (torch.Size([10, 3]), True)
    """

    image: torch.Tensor
    origin: Vector
    rotation: Optional[torch.Tensor] = None
    texel: float = 1.0
    half_extents: Optional[Vector] = None
    sigma: float = 0.5

    def __post_init__(self) -> None:
        check_shape(self.image, "image", ["3", "h", "w"])
        if not bool(torch.isfinite(self.image).all()):
            raise ValueError("`image` must be finite")
        object.__setattr__(self, "origin", as_vector(self.origin, "origin"))
        rotation = torch.eye(3, dtype=torch.float64) if self.rotation is None else self.rotation
        rotation = torch.as_tensor(rotation, dtype=torch.float64).detach().cpu()
        check_shape(rotation, "rotation", ["3", "3"])
        if float((rotation.T @ rotation - torch.eye(3, dtype=torch.float64)).abs().max()) > 1e-6:
            raise ValueError("`rotation` (3, 3) must be orthonormal (R^T R = I)")
        object.__setattr__(self, "rotation", rotation)
        if not float(self.texel) > 0:
            raise ValueError(f"`texel` must be > 0 scene units, got {self.texel!r}")
        if self.half_extents is not None:
            half = as_vector(self.half_extents, "half_extents")
            if bool((half <= 0).any()):
                raise ValueError(f"`half_extents` must be positive, got {half.tolist()}")
            object.__setattr__(self, "half_extents", half)
        if not float(self.sigma) > 0:
            raise ValueError(f"`sigma` must be > 0 pixels, got {self.sigma!r}")
        object.__setattr__(self, "_levels", mip_pyramid(self.image.detach().cpu().clamp(0.0, 1.0)))

    def texel_coordinates(self, points: torch.Tensor) -> torch.Tensor:
        """Unfolded texel coordinates ``(P, 2)`` float64 of flat world ``points (P, 3)``."""
        local = (points.to(torch.float64) - self.origin) @ self.rotation
        if self.half_extents is None:
            return local[:, :2] / self.texel
        face = (local.abs() / self.half_extents).argmax(dim=-1)
        width = float(self.image.shape[-1]) * self.texel
        uv = torch.empty(local.shape[0], 2, dtype=torch.float64)
        for axis, (first, second) in enumerate(_FACE_AXES):
            on_face = face == axis
            shift = _FACE_SHIFT[axis] * width
            uv[on_face] = local[on_face][:, [first, second]] + shift
        return uv / self.texel

    def _level(self, footprint: torch.Tensor) -> torch.Tensor:
        """Fractional mip level ``(P,)`` of the footprint ``(P, 2, 3)``."""
        size = footprint.to(torch.float64).norm(dim=-1).amax(dim=-1) * (2.0 * self.sigma) / self.texel
        return size.clamp_min(1.0).log2().clamp(max=len(self._levels) - 1)

    def __call__(self, points: torch.Tensor, footprint: Optional[torch.Tensor] = None) -> torch.Tensor:
        """RGB ``(..., 3)`` float32 at world ``points (..., 3)``; ``footprint (..., 2, 3)`` anti-aliases."""
        check_shape(points, "points", ["*", "3"])
        flat = points.reshape(-1, 3)
        uv = self.texel_coordinates(flat)
        height, width = self.image.shape[-2:]
        grid = torch.stack([_mirror(uv[:, 0], width) / width, _mirror(uv[:, 1], height) / height], dim=-1)
        grid = (2.0 * grid - 1.0).to(torch.float32)[None, None]  # (1, 1, P, 2), align_corners=False
        if footprint is None:
            rgb = self._sample(0, grid)
        else:
            check_shape(footprint, "footprint", ["*", "2", "3"])
            rgb = self._trilinear(grid, self._level(footprint.reshape(-1, 2, 3)))
        return rgb.clamp_(0.0, 1.0).reshape(*points.shape[:-1], 3)

    def _sample(self, level: int, grid: torch.Tensor) -> torch.Tensor:
        image = self._levels[level][None]
        out = F.grid_sample(image, grid, mode="bilinear", padding_mode="border", align_corners=False)
        return out[0, :, 0].T  # (P, 3)

    def _trilinear(self, grid: torch.Tensor, level: torch.Tensor) -> torch.Tensor:
        low = level.floor()
        weight = (level - low).to(torch.float32)[:, None]
        rgb = torch.zeros(grid.shape[2], 3, dtype=torch.float32)
        for index in range(int(low.min()), min(int(low.max()) + 2, len(self._levels))):
            lower, upper = low == index, low == index - 1
            if not bool((lower | upper).any()):
                continue
            sampled = self._sample(index, grid)
            rgb += torch.where(lower[:, None], 1.0 - weight, torch.zeros_like(weight)) * sampled
            rgb += torch.where(upper[:, None], weight, torch.zeros_like(weight)) * sampled
        return rgb


def texel_for_footprint(depth: float, focal: float, pixels_per_texel: float) -> float:
    """World texel size so that one texel spans ``pixels_per_texel`` pixels at ``depth`` (``depth / focal``)."""
    if not (depth > 0 and focal > 0 and pixels_per_texel > 0) or math.isinf(depth):
        raise ValueError("`depth`, `focal` and `pixels_per_texel` must be finite and > 0")
    return pixels_per_texel * depth / focal
