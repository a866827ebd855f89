"""Analytic scene primitives: planes / rectangles, oriented boxes and spheres, each with a world texture.

Convention:
    World coordinates in scene units (mm). Parameters are stored as float64 tensors. ``intersect``
    follows :mod:`mvsblocks.synthetic.raycast`: ``(t (P,), normal (P, 3))`` with ``t = inf`` on a miss.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Optional, Union

import torch

from mvsblocks.synthetic.raycast import intersect_box, intersect_plane, intersect_sphere
from mvsblocks.synthetic.textures import ConstantTexture, Texture
from mvsblocks.validation import check_shape

__all__ = ["Box", "Plane", "Primitive", "Sphere", "as_vector", "plane_axes"]

Vector = Union[torch.Tensor, Sequence[float]]


def as_vector(value: Vector, name: str, size: int = 3) -> torch.Tensor:
    """``value`` as a float64 CPU tensor of shape ``(size,)``; raises naming ``name`` otherwise."""
    tensor = torch.as_tensor(value, dtype=torch.float64).detach().cpu()
    check_shape(tensor, name, [str(size)])
    if not bool(torch.isfinite(tensor).all()):
        raise ValueError(f"`{name}` must be finite, got {tensor.tolist()}")
    return tensor


def _unit(value: Vector, name: str) -> torch.Tensor:
    vector = as_vector(value, name)
    norm = float(vector.norm())
    if norm < 1e-12:
        raise ValueError(f"`{name}` must be a non-zero (3,) vector, got {vector.tolist()}")
    return vector / norm


def plane_axes(normal: torch.Tensor, hint: Optional[torch.Tensor] = None) -> torch.Tensor:
    """Orthonormal in-plane axes ``(2, 3)`` of a unit ``normal (3,)``; the first is closest to ``hint``."""
    if hint is None or float(torch.linalg.cross(hint, normal).norm()) < 1e-6:
        candidates = torch.eye(3, dtype=torch.float64)
        hint = candidates[int((candidates @ normal).abs().argmin())]
    first = hint - (hint @ normal) * normal
    first = first / first.norm()
    return torch.stack([first, torch.linalg.cross(normal, first)], dim=0)


def _default_texture() -> Texture:
    return ConstantTexture()


@dataclass(frozen=True, eq=False)
class Plane:
    """An infinite plane, or a rectangle when ``half_extents`` is given.

    Args:
        point: a point on the plane ``(3,)`` (the rectangle's centre).
        normal: plane normal ``(3,)`` (normalised on construction).
        texture: world texture of the surface.
        half_extents: optional ``(2,)`` half sizes of a rectangle along ``axes``.
        axis_hint: optional ``(3,)`` direction for the rectangle's first axis (projected onto the plane).

    Example:
        >>> plane = Plane(point=(0, 0, 500.0), normal=(0, 0, -1.0))
        >>> ray = torch.tensor([[0, 0, 1.0]], dtype=torch.float64)
        >>> t, n = plane.intersect(torch.zeros(3, dtype=torch.float64), ray)
        >>> t.tolist()
        [500.0]
    """

    point: Vector
    normal: Vector
    texture: Texture = field(default_factory=_default_texture)
    half_extents: Optional[Vector] = None
    axis_hint: Optional[Vector] = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", as_vector(self.point, "point"))
        object.__setattr__(self, "normal", _unit(self.normal, "normal"))
        if self.half_extents is not None:
            half = as_vector(self.half_extents, "half_extents", size=2)
            if bool((half <= 0).any()):
                raise ValueError(f"`half_extents` must be positive, got {half.tolist()}")
            object.__setattr__(self, "half_extents", half)
        hint = None if self.axis_hint is None else _unit(self.axis_hint, "axis_hint")
        object.__setattr__(self, "axis_hint", hint)

    @property
    def axes(self) -> torch.Tensor:
        """Orthonormal in-plane axes ``(2, 3)``."""
        return plane_axes(self.normal, self.axis_hint)

    def intersect(self, origin: torch.Tensor, directions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(t (P,), normal (P, 3))`` for rays from ``origin (3,)`` along ``directions (P, 3)``."""
        axes = None if self.half_extents is None else self.axes
        return intersect_plane(origin, directions, self.point, self.normal, self.half_extents, axes)


@dataclass(frozen=True, eq=False)
class Box:
    """An oriented box.

    Args:
        center: ``(3,)``.
        half_extents: ``(3,)`` half sizes along the box axes.
        rotation: box→world rotation ``(3, 3)`` (columns are the box axes); identity if ``None``.
        texture: world texture of the surface.

    Example:
        >>> box = Box(center=(0, 0, 100.0), half_extents=(10, 10, 10.0))
        >>> ray = torch.tensor([[0, 0, 1.0]], dtype=torch.float64)
        >>> box.intersect(torch.zeros(3, dtype=torch.float64), ray)[0]
        tensor([90.], dtype=torch.float64)
    """

    center: Vector
    half_extents: Vector
    rotation: Optional[torch.Tensor] = None
    texture: Texture = field(default_factory=_default_texture)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", as_vector(self.center, "center"))
        half = as_vector(self.half_extents, "half_extents")
        if bool((half <= 0).any()):
            raise ValueError(f"`half_extents` must be positive, got {half.tolist()}")
        object.__setattr__(self, "half_extents", half)
        rotation = torch.eye(3, dtype=torch.float64) if self.rotation is None else self.rotation
        rotation = torch.as_tensor(rotation, dtype=torch.float64).detach().cpu()
        check_shape(rotation, "rotation", ["3", "3"])
        eye = torch.eye(3, dtype=torch.float64)
        if float((rotation.T @ rotation - eye).abs().max()) > 1e-6 or float(torch.linalg.det(rotation)) < 0:
            raise ValueError("`rotation` (3, 3) must be a proper rotation matrix (R^T R = I, det = +1)")
        object.__setattr__(self, "rotation", rotation)

    def intersect(self, origin: torch.Tensor, directions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(t (P,), normal (P, 3))`` for rays from ``origin (3,)`` along ``directions (P, 3)``."""
        return intersect_box(origin, directions, self.center, self.rotation, self.half_extents)


@dataclass(frozen=True, eq=False)
class Sphere:
    """A sphere.

    Args:
        center: ``(3,)``.
        radius: ``> 0``.
        texture: world texture of the surface.

    Example:
        >>> ball = Sphere(center=(0, 0, 100.0), radius=10.0)
        >>> ray = torch.tensor([[0, 0, 1.0]], dtype=torch.float64)
        >>> ball.intersect(torch.zeros(3, dtype=torch.float64), ray)[0]
        tensor([90.], dtype=torch.float64)
    """

    center: Vector
    radius: float
    texture: Texture = field(default_factory=_default_texture)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", as_vector(self.center, "center"))
        if not float(self.radius) > 0:
            raise ValueError(f"`radius` must be > 0, got {self.radius!r}")
        object.__setattr__(self, "radius", float(self.radius))

    def intersect(self, origin: torch.Tensor, directions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(t (P,), normal (P, 3))`` for rays from ``origin (3,)`` along ``directions (P, 3)``."""
        return intersect_sphere(origin, directions, self.center, self.radius)


Primitive = Union[Plane, Box, Sphere]
