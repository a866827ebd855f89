"""Random DTU-like scenes made of analytic primitives, with difficulty knobs.

Convention:
    World units are mm. The scene is built around ``target`` (the point a
    :func:`~mvsblocks.synthetic.rigs.dtu_like_rig` looks at) for cameras on the ``-z`` side at
    ~``distance`` mm, world +y pointing down (OpenCV-like). Objects fill a cube of ``extent`` mm around
    ``target``; the backdrop is a large plane behind it (``+z``), the optional ground a plane below it
    (``+y``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Optional

import torch

from mvsblocks.synthetic.primitives import Box, Plane, Primitive, Sphere, as_vector
from mvsblocks.synthetic.textures import ConstantTexture, Texture, make_texture
from mvsblocks.validation import check_positive_int

__all__ = ["Difficulty", "Scene", "random_rotation", "random_scene"]


@dataclass(frozen=True)
class Scene:
    """A set of primitives rendered together (closest hit wins).

    Args:
        primitives: the primitives, e.g. ``(Plane(...), Box(...), Sphere(...))``.

    Example:
        >>> scene = Scene((Plane((0, 0, 800.0), (0, 0, -1.0)), Sphere((0, 0, 600.0), 50.0)))
        >>> len(scene.primitives)
        2
    """

    primitives: tuple[Primitive, ...]

    def __post_init__(self) -> None:
        primitives = tuple(self.primitives)
        if not primitives:
            raise ValueError("`primitives` must hold at least one Plane, Box or Sphere")
        for index, prim in enumerate(primitives):
            if not isinstance(prim, (Plane, Box, Sphere)):
                raise TypeError(f"`primitives[{index}]` must be a Plane, Box or Sphere, got {type(prim).__name__}")
        object.__setattr__(self, "primitives", primitives)


@dataclass(frozen=True)
class Difficulty:
    """Knobs of :func:`random_scene`; the defaults give a mild, fully textured scene.

    Args:
        num_objects: boxes and spheres (and small rectangles) floating around the target.
        textureless: probability that a primitive has a constant colour (texture-less region).
        low_contrast: probability that a textured primitive has low contrast (``low_contrast_level``).
        low_contrast_level: the contrast of low-contrast primitives, in ``[0, 1]``.
        thin_structures: number of thin poles/slabs (a few mm thick) added.
        depth_gap: extra distance (mm) between the objects and the backdrop; objects then float in front
            of a far backdrop, giving large depth discontinuities.
        backdrop: add a large (slightly tilted) plane behind the objects, so every pixel hits something.
        ground: add a ground plane below the objects.
    """

    num_objects: int = 6
    textureless: float = 0.0
    low_contrast: float = 0.0
    low_contrast_level: float = 0.1
    thin_structures: int = 0
    depth_gap: float = 0.0
    backdrop: bool = True
    ground: bool = False

    def __post_init__(self) -> None:
        check_positive_int(self.num_objects, "num_objects", minimum=0)
        check_positive_int(self.thin_structures, "thin_structures", minimum=0)
        for name in ("textureless", "low_contrast", "low_contrast_level"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"`{name}` must be in [0, 1], got {getattr(self, name)!r}")
        if not self.depth_gap >= 0.0:
            raise ValueError(f"`depth_gap` must be >= 0 mm, got {self.depth_gap!r}")


class _Sampler:
    """Small helpers over one :class:`torch.Generator` (float draws as Python floats)."""

    def __init__(self, seed: int) -> None:
        self.gen = torch.Generator().manual_seed(int(seed))

    def uniform(self, low: float, high: float) -> float:
        return low + (high - low) * float(torch.rand((), generator=self.gen, dtype=torch.float64))

    def vector(self, low: float, high: float) -> torch.Tensor:
        return low + (high - low) * torch.rand(3, generator=self.gen, dtype=torch.float64)

    def seed(self) -> int:
        return int(torch.randint(0, 2**31 - 1, (), generator=self.gen))

    def chance(self, probability: float) -> bool:
        return self.uniform(0.0, 1.0) < probability


def random_rotation(gen: torch.Generator) -> torch.Tensor:
    """A uniformly random rotation ``(3, 3)`` float64 (QR of a Gaussian matrix, sign-fixed, det +1)."""
    q, r = torch.linalg.qr(torch.randn(3, 3, generator=gen, dtype=torch.float64))
    q = q * torch.sign(torch.diagonal(r))[None, :]
    if float(torch.linalg.det(q)) < 0:
        q[:, 0] = -q[:, 0]
    return q


def _tilted_normal(base: Sequence[float], max_tilt_deg: float, rng: _Sampler) -> torch.Tensor:
    """``base`` tilted by up to ``max_tilt_deg`` in a random direction."""
    base_t = as_vector(base, "base")
    tilt = math.radians(rng.uniform(0.0, max_tilt_deg))
    perp = torch.linalg.cross(base_t, torch.nn.functional.normalize(rng.vector(-1.0, 1.0), dim=0))
    perp = perp / perp.norm().clamp_min(1e-12)
    return math.cos(tilt) * base_t + math.sin(tilt) * perp


def _texture(rng: _Sampler, difficulty: Difficulty, scale: float, contrast: float) -> Texture:
    if rng.chance(difficulty.textureless):
        return ConstantTexture(tuple(rng.vector(0.2, 0.8).tolist()))
    if rng.chance(difficulty.low_contrast):
        contrast = contrast * difficulty.low_contrast_level
    return make_texture(rng.seed(), scale=scale, contrast=contrast)


def _random_object(rng: _Sampler, center: torch.Tensor, texture: Texture) -> Primitive:
    kind = rng.uniform(0.0, 1.0)
    if kind < 0.45:
        return Box(center, rng.vector(15.0, 45.0), random_rotation(rng.gen), texture)
    if kind < 0.85:
        return Sphere(center, rng.uniform(15.0, 45.0), texture)
    normal = _tilted_normal((0.0, 0.0, -1.0), 50.0, rng)
    return Plane(center, normal, texture, half_extents=(rng.uniform(20, 60), rng.uniform(20, 60)))


def _thin_structure(rng: _Sampler, center: torch.Tensor, texture: Texture) -> Box:
    """A pole or slab: one long axis, one or two axes only a few mm thick."""
    thickness = rng.uniform(1.0, 3.0)
    half = torch.tensor([thickness, rng.uniform(60.0, 120.0), rng.uniform(thickness, 10.0)], dtype=torch.float64)
    return Box(center, half, random_rotation(rng.gen), texture)


def random_scene(
    seed: int = 0,
    difficulty: Optional[Difficulty] = None,
    *,
    texture_scale: float = 3.0,
    contrast: float = 1.0,
    target: Sequence[float] = (0.0, 0.0, 0.0),
    extent: float = 120.0,
    backdrop_distance: float = 180.0,
) -> Scene:
    """A random scene of boxes, spheres and rectangles in front of a backdrop, deterministic in ``seed``.

    Args:
        seed: random seed.
        difficulty: the :class:`Difficulty` knobs; ``Difficulty()`` if ``None``.
        texture_scale: shortest texture wavelength (mm); about 6 pixel footprints (``depth / focal``) keeps
            the texture well sampled, see :func:`~mvsblocks.synthetic.textures.make_texture`.
        contrast: texture contrast of normal primitives, in ``[0, 1]``.
        target: the scene centre ``(3,)``.
        extent: object centres lie within ``target ± extent`` in x and y (``± extent / 2`` in z).
        backdrop_distance: distance of the backdrop behind ``target`` along +z (plus ``depth_gap``).

    Returns:
        The :class:`Scene`; the backdrop and ground (if any) come first, then the objects.

    Convention:
        See the module docstring (cameras on the -z side, +y down, mm).

    Example:
        >>> scene = random_scene(0, Difficulty(num_objects=3, thin_structures=1))
        >>> len(scene.primitives)
        5
    """
    difficulty = Difficulty() if difficulty is None else difficulty
    if not texture_scale > 0:
        raise ValueError(f"`texture_scale` must be > 0 mm, got {texture_scale!r}")
    if not 0.0 <= contrast <= 1.0:
        raise ValueError(f"`contrast` must be in [0, 1], got {contrast!r}")
    rng = _Sampler(seed)
    center = as_vector(target, "target")
    primitives: list[Primitive] = []
    if difficulty.backdrop:
        depth = backdrop_distance + difficulty.depth_gap
        point = center + torch.tensor([0.0, 0.0, depth], dtype=torch.float64)
        normal = _tilted_normal((0.0, 0.0, -1.0), 20.0, rng)
        primitives.append(Plane(point, normal, _texture(rng, difficulty, texture_scale, contrast)))
    if difficulty.ground:
        point = center + torch.tensor([0.0, extent * 0.9, 0.0], dtype=torch.float64)
        primitives.append(Plane(point, (0.0, -1.0, 0.0), _texture(rng, difficulty, texture_scale, contrast)))
    spread = torch.tensor([extent, extent, extent / 2], dtype=torch.float64)
    for _ in range(difficulty.num_objects):
        position = center + spread * rng.vector(-1.0, 1.0)
        primitives.append(_random_object(rng, position, _texture(rng, difficulty, texture_scale, contrast)))
    for _ in range(difficulty.thin_structures):
        position = center + spread * rng.vector(-0.8, 0.8)
        primitives.append(_thin_structure(rng, position, _texture(rng, difficulty, texture_scale, contrast)))
    if not primitives:
        raise ValueError("`difficulty` must ask for at least one primitive (objects, thin structures or backdrop)")
    return Scene(tuple(primitives))
