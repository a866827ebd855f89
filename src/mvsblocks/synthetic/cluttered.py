"""Cluttered scenes of photo-like surfaces in a reference camera's frustum (the realistic generator's geometry).

A scene holds a tilted background plane, often a floor and a side wall, and many boxes, spheres, slanted
panels and thin poles at depths spread log-uniformly between ``near`` and ``far``, so that they occlude
one another. Every surface carries a :class:`~.raster.RasterTexture` from
:data:`~.patterns.TEXTURE_SOURCES` with natural statistics, a random scale of 0.35-2.5 pixels per texel
at its depth, hard regions (texture-less and low-contrast surfaces, flat and repetitive patches inside
surfaces) and a :class:`~.shading.Material`; the :class:`~.shading.Lighting` adds shadow bands.

Convention:
    World coordinates are the reference camera's (+z forward, +y down), scene units mm; ``K0`` is the
    reference intrinsic matrix at ``height × width``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch

from mvsblocks.synthetic.draws import Draws
from mvsblocks.synthetic.patterns import TEXTURE_SOURCES, texture_raster
from mvsblocks.synthetic.primitives import Box, Plane, Primitive, Sphere, plane_axes
from mvsblocks.synthetic.raster import RasterTexture
from mvsblocks.synthetic.realism import Realism
from mvsblocks.synthetic.scene import Scene, random_rotation
from mvsblocks.synthetic.shading import Lighting, Material, ShadowBand

__all__ = ["RealisticScene", "cluttered_scene"]

#: distinct rasters a scene can draw per source (dead leaves: more, they are the richest family)
_RASTERS_PER_SOURCE = {"dead_leaves": 256}
_RASTERS_DEFAULT = 64


class RealisticScene(NamedTuple):
    """A cluttered scene with its materials (one per primitive) and lighting."""

    scene: Scene
    materials: tuple[Material, ...]
    lighting: Lighting


def _source(draw: Draws, split: str, textureless: bool) -> str:
    if textureless:
        return "gradient"
    sources = TEXTURE_SOURCES[split]
    photos = [s for s in sources if s.startswith("photo:")]
    weights = {"dead_leaves": 0.3, "gradient": 0.06, "stripes": 0.1, "text": 0.09}
    names = [*weights, *photos]
    return draw.pick(names, [*weights.values(), *([0.45 / len(photos)] * len(photos))])


def _patch(image: torch.Tensor, draw: Draws, replacement: torch.Tensor) -> torch.Tensor:
    """``image`` with a soft ellipse replaced by ``replacement`` (same shape)."""
    size = image.shape[-1]
    coords = torch.arange(size, dtype=torch.float32) + 0.5
    cx, cy = draw.uniform(0, size), draw.uniform(0, size)
    rx, ry = draw.uniform(0.1, 0.4) * size, draw.uniform(0.1, 0.4) * size
    dist = ((coords[None, :] - cx) / rx) ** 2 + ((coords[:, None] - cy) / ry) ** 2
    inside = torch.sigmoid((1.0 - dist) * 8.0)
    return image * (1 - inside) + replacement * inside


def _raster(draw: Draws, realism: Realism, split: str) -> torch.Tensor:
    textureless = draw.chance(realism.textureless)
    source = _source(draw, split, textureless)
    count = _RASTERS_PER_SOURCE.get(source, _RASTERS_DEFAULT)
    image = texture_raster(source, draw.integer(0, count - 1), split)
    mean = image.mean(dim=(1, 2), keepdim=True)
    contrast = draw.uniform(0.0, 0.15) if textureless else 1.0
    if not textureless and draw.chance(realism.low_contrast):
        contrast = draw.uniform(0.1, 0.3)
    gains = torch.tensor([draw.uniform(0.75, 1.25) for _ in range(3)])[:, None, None]
    image = ((mean + contrast * (image - mean)) * gains).clamp(0.0, 1.0)
    if draw.chance(realism.flat_patches):
        image = _patch(image, draw, image.mean(dim=(1, 2), keepdim=True).expand_as(image))
    if draw.chance(realism.repetitive_patches):
        image = _patch(image, draw, texture_raster("stripes", draw.integer(0, _RASTERS_DEFAULT - 1), split))
    return image


class _Builder:
    def __init__(self, draw: Draws, realism: Realism, split: str, focal: float) -> None:
        self.draw, self.realism, self.split, self.focal = draw, realism, split, focal
        self.primitives: list[Primitive] = []
        self.materials: list[Material] = []

    def texture(self, depth: float, origin, rotation, half_extents=None, offset=None) -> RasterTexture:
        texel = self.draw.log_uniform(0.35, 2.5) * depth / self.focal
        image = _raster(self.draw, self.realism, self.split)
        origin = origin if offset is None else origin + offset * texel  # planar: any texel at the point
        return RasterTexture(image, origin, rotation, texel, half_extents)

    def material(self) -> Material:
        if not self.draw.chance(self.realism.specular):
            return Material()
        return Material(self.draw.uniform(*self.realism.specular_strength), self.draw.log_uniform(8.0, 128.0))

    def plane(self, point: torch.Tensor, normal: torch.Tensor, depth: float, half_extents=None) -> None:
        normal = normal / normal.norm()
        axes = plane_axes(normal)
        frame = torch.stack([axes[0], axes[1], normal], dim=1)
        shift = frame[:, :2] @ torch.tensor([self.draw.uniform(0, 1e4), self.draw.uniform(0, 1e4)], dtype=torch.float64)
        texture = self.texture(depth, point, frame, offset=shift)
        self.primitives.append(Plane(point, normal, texture, half_extents=half_extents, axis_hint=axes[0]))
        self.materials.append(self.material())

    def box(self, centre: torch.Tensor, half: torch.Tensor, depth: float) -> None:
        rotation = random_rotation(self.draw.gen)
        self.primitives.append(Box(centre, half, rotation, self.texture(depth, centre, rotation, half)))
        self.materials.append(self.material())

    def sphere(self, centre: torch.Tensor, radius: float, depth: float) -> None:
        rotation = random_rotation(self.draw.gen)
        half = torch.full((3,), radius, dtype=torch.float64)
        self.primitives.append(Sphere(centre, radius, self.texture(depth, centre, rotation, half)))
        self.materials.append(self.material())


def _tilted(draw: Draws, base: tuple[float, float, float], max_degrees: float) -> torch.Tensor:
    base_t = torch.tensor(base, dtype=torch.float64)
    tilt = math.radians(draw.uniform(0.0, max_degrees))
    perp = torch.linalg.cross(base_t, torch.nn.functional.normalize(torch.randn(3, generator=draw.gen).double(), dim=0))
    perp = perp / perp.norm().clamp_min(1e-12)
    return math.cos(tilt) * base_t + math.sin(tilt) * perp


def _room(builder: _Builder, K0: torch.Tensor, height: int, width: int, distance: float, far: float) -> None:
    draw = builder.draw
    builder.plane(torch.tensor([0.0, 0.0, far], dtype=torch.float64), _tilted(draw, (0.0, 0.0, -1.0), 25.0), far)
    if draw.chance(0.55):  # a floor below the target, visible in the lower rows
        drop = distance * draw.uniform(0.25, 0.8) * (height / 2) / float(K0[1, 1])
        normal = _tilted(draw, (0.0, -1.0, 0.0), 8.0)
        builder.plane(torch.tensor([0.0, drop, distance], dtype=torch.float64), normal, distance)
    if draw.chance(0.25):  # a side wall
        side = draw.pick([-1.0, 1.0]) * distance * draw.uniform(0.4, 0.9) * (width / 2) / float(K0[0, 0])
        normal = _tilted(draw, (-side / abs(side), 0.0, 0.0), 10.0)
        builder.plane(torch.tensor([side, 0.0, distance], dtype=torch.float64), normal, distance)


def _object(builder: _Builder, K0: torch.Tensor, height: int, width: int, near: float, far: float) -> None:
    draw = builder.draw
    depth = draw.log_uniform(near, far * 0.9)
    pixel = torch.tensor([draw.uniform(-0.1, 1.1) * width, draw.uniform(-0.1, 1.1) * height, 1.0], dtype=torch.float64)
    centre = depth * (torch.linalg.inv(K0) @ pixel)
    size = depth / builder.focal * width * draw.log_uniform(0.03, 0.3)
    if draw.chance(builder.realism.thin):
        thick = max(1.5 * depth / builder.focal, size * draw.uniform(0.02, 0.08))
        builder.box(centre, torch.tensor([thick, size * draw.uniform(2.0, 5.0), thick * draw.uniform(1.0, 3.0)]), depth)
        return
    kind = draw.uniform(0.0, 1.0)
    if kind < 0.4:
        builder.box(centre, size * torch.tensor([draw.uniform(0.3, 1.0) for _ in range(3)], dtype=torch.float64), depth)
    elif kind < 0.7:
        builder.sphere(centre, size, depth)
    else:
        normal = _tilted(draw, (0.0, 0.0, -1.0), 70.0)
        builder.plane(
            centre, normal, depth, half_extents=(size * draw.uniform(0.5, 1.5), size * draw.uniform(0.5, 1.5))
        )


def _lighting(
    draw: Draws, realism: Realism, K0: torch.Tensor, size: tuple[int, int], near: float, far: float
) -> Lighting:
    height, width = size
    direction = (draw.uniform(-1.0, 1.0), draw.uniform(-1.0, -0.2), draw.uniform(-1.0, -0.3))
    shadows = []
    for _ in range(draw.integer(0, realism.shadows)):
        depth = draw.uniform(near, far)
        point = depth * (
            torch.linalg.inv(K0) @ torch.tensor([draw.uniform(0, width), draw.uniform(0, height), 1.0]).double()
        )
        radius = depth / float(K0[0, 0]) * width * draw.uniform(0.03, 0.15)
        shadows.append(ShadowBand(point, radius, radius * draw.uniform(0.05, 0.4), draw.uniform(0.3, 0.7)))
    colour = (1.0 + draw.uniform(-0.1, 0.1), 1.0, 1.0 + draw.uniform(-0.1, 0.1))
    return Lighting(direction, draw.uniform(0.25, 0.6), colour, tuple(shadows))


def cluttered_scene(
    gen: torch.Generator,
    K0: torch.Tensor,
    height: int,
    width: int,
    *,
    distance: float,
    near: float,
    far: float,
    realism: Realism,
    split: str = "train",
) -> RealisticScene:
    """A cluttered scene in the frustum of a reference camera ``K0`` (see the module docstring).

    Args:
        gen: the random generator (the scene is deterministic in its state).
        K0: ``(3, 3)`` reference intrinsics at ``height × width``.
        height: ``H``.
        width: ``W``.
        distance: depth of the target (floor and walls are placed around it).
        near: the nearest object depth.
        far: the background depth (> ``near``).
        realism: the :class:`~.realism.Realism` knobs.
        split: ``"train"`` or ``"heldout"`` texture sources.

    Returns:
        :class:`RealisticScene`.

    Example:
        >>> from mvsblocks.synthetic.rigs import pinhole_intrinsics
        >>> K0 = pinhole_intrinsics(32, 48, 40.0)
        >>> out = cluttered_scene(torch.Generator().manual_seed(0), K0, 32, 48, distance=500.0, near=300.0,
        ...                       far=900.0, realism=Realism(objects=(3, 3)))
        >>> len(out.materials) == len(out.scene.primitives)
        True
    """
    if not 0 < near < far:
        raise ValueError(f"need 0 < `near` < `far`, got {near!r}, {far!r}")
    if split not in TEXTURE_SOURCES:
        raise ValueError(f"`split` must be one of {tuple(TEXTURE_SOURCES)}, got {split!r}")
    K0 = torch.as_tensor(K0, dtype=torch.float64)
    draw = Draws(gen)
    builder = _Builder(draw, realism, split, float(K0[0, 0]))
    _room(builder, K0, height, width, distance, far)
    for _ in range(draw.integer(*realism.objects)):
        _object(builder, K0, height, width, near, far)
    lighting = _lighting(draw, realism, K0, (height, width), near, far)
    return RealisticScene(Scene(tuple(builder.primitives)), tuple(builder.materials), lighting)
