"""View-dependent shading of cast views: Lambert + Blinn–Phong highlights and cast-shadow-like darkening.

Only colours change here; the geometry (depth, masks) comes from the ray cast and stays exact.

Convention:
    For a hit with unit normal ``n`` (flipped to face the camera), unit direction to the light ``l``,
    direction to the camera ``v = -d / |d|`` and half vector ``h = (l + v) / |l + v|``, the linear radiance
    is ``albedo · (ambient + (1 - ambient) · s · max(0, n·l)) + k_s · s · max(0, n·h)^shininess · [n·l > 0]``
    times the light colour (no highlight on a surface facing away from the light), where ``s ∈ [0, 1]``
    is the product of the :class:`ShadowBand` factors at the hit point. The highlight depends on ``v``, so
    it moves with the viewpoint (a photo-inconsistency every real MVS method meets); the albedo and
    shadows are functions of the world point only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import torch

from mvsblocks.synthetic.primitives import Primitive, Vector, as_vector
from mvsblocks.synthetic.raycast import surface_footprint
from mvsblocks.synthetic.render import ViewHits

__all__ = ["Lighting", "Material", "ShadowBand", "shade_view", "shadow_factor"]


@dataclass(frozen=True)
class Material:
    """Blinn–Phong parameters of one primitive.

    Args:
        specular: highlight strength ``k_s >= 0`` (0: matte).
        shininess: highlight exponent ``> 0`` (larger: smaller, sharper highlight).
    """

    specular: float = 0.0
    shininess: float = 32.0

    def __post_init__(self) -> None:
        if not float(self.specular) >= 0:
            raise ValueError(f"`specular` must be >= 0, got {self.specular!r}")
        if not float(self.shininess) > 0:
            raise ValueError(f"`shininess` must be > 0, got {self.shininess!r}")


@dataclass(frozen=True, eq=False)
class ShadowBand:
    """A soft cylinder of darkening along the light direction, as if an unseen occluder cast a shadow.

    Args:
        point: a point of the cylinder's axis ``(3,)`` (world).
        radius: cylinder radius (scene units, > 0).
        softness: width of the penumbra (scene units, > 0).
        strength: darkening in the umbra, in ``[0, 1]``.
    """

    point: Vector
    radius: float
    softness: float
    strength: float = 0.6

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", as_vector(self.point, "point"))
        for name in ("radius", "softness"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"`{name}` must be > 0, got {getattr(self, name)!r}")
        if not 0.0 <= float(self.strength) <= 1.0:
            raise ValueError(f"`strength` must be in [0, 1], got {self.strength!r}")


@dataclass(frozen=True, eq=False)
class Lighting:
    """A directional light with an ambient term, a colour and shadow bands.

    Args:
        direction: world direction towards the light ``(3,)`` (normalised here).
        ambient: ambient share in ``[0, 1]``.
        colour: light RGB ``(3,)``, non-negative.
        shadows: :class:`ShadowBand` s (axes along ``direction``).
    """

    direction: Vector = (0.3, -0.6, -1.0)
    ambient: float = 0.35
    colour: Vector = (1.0, 1.0, 1.0)
    shadows: tuple[ShadowBand, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        direction = as_vector(self.direction, "direction")
        if float(direction.norm()) < 1e-12:
            raise ValueError("`direction` must be non-zero")
        object.__setattr__(self, "direction", direction / direction.norm())
        if not 0.0 <= float(self.ambient) <= 1.0:
            raise ValueError(f"`ambient` must be in [0, 1], got {self.ambient!r}")
        colour = as_vector(self.colour, "colour")
        if bool((colour < 0).any()):
            raise ValueError(f"`colour` must be non-negative, got {colour.tolist()}")
        object.__setattr__(self, "colour", colour)
        object.__setattr__(self, "shadows", tuple(self.shadows))


def shadow_factor(points: torch.Tensor, lighting: Lighting) -> torch.Tensor:
    """Product of the shadow bands' factors ``1 - strength · σ((radius - dist) / softness)``, ``(P,)``."""
    factor = torch.ones(points.shape[0], dtype=torch.float64)
    light = lighting.direction
    for band in lighting.shadows:
        offset = points - band.point
        across = offset - (offset @ light)[:, None] * light
        inside = torch.sigmoid((band.radius - across.norm(dim=-1)) / band.softness)
        factor = factor * (1.0 - band.strength * inside)
    return factor


def _albedo(primitives: Sequence[Primitive], view: ViewHits, points: torch.Tensor, antialias: bool) -> torch.Tensor:
    rays, hits = view
    rgb = torch.zeros(points.shape[0], 3, dtype=torch.float32)
    footprint = surface_footprint(rays, hits.depth, hits.normal) if antialias else None
    for index, prim in enumerate(primitives):
        select = (hits.index == index).nonzero().squeeze(-1)
        if select.numel():
            rgb[select] = prim.texture(points[select], None if footprint is None else footprint[select])
    return rgb


def shade_view(
    primitives: Sequence[Primitive],
    materials: Sequence[Material],
    view: ViewHits,
    lighting: Lighting,
    *,
    antialias: bool = True,
) -> torch.Tensor:
    """Linear radiance ``(3, H, W)`` float32 (not clamped) of one cast view (see the module docstring).

    Args:
        primitives: the scene's primitives, in the order :func:`~.render.cast_views` indexed them.
        materials: one :class:`Material` per primitive.
        view: a :class:`~.render.ViewHits` from :func:`~.render.cast_views`.
        lighting: the :class:`Lighting`.
        antialias: pre-filter textures at each pixel's footprint.

    Example:
        >>> from mvsblocks.synthetic import Plane, cast_views, horizontal_rig
        >>> K, E = horizontal_rig(1, 8, 10, focal=20.0, baseline=1.0)
        >>> plane = Plane((0, 0, 300.0), (0, 0, -1.0))
        >>> view = cast_views([plane], K, E, 8, 10)[0]
        >>> shade_view([plane], [Material(0.5)], view, Lighting()).shape
        torch.Size([3, 8, 10])
    """
    if len(materials) != len(primitives):
        raise ValueError(f"`materials` must hold one Material per primitive ({len(primitives)}), got {len(materials)}")
    rays, hits = view
    height, width = rays.size
    hit = hits.index >= 0
    depth = torch.where(hit, hits.depth, torch.zeros_like(hits.depth))
    points = rays.origin + depth[:, None] * rays.directions
    albedo = _albedo(primitives, view, points, antialias).to(torch.float64)
    to_camera = torch.nn.functional.normalize(-rays.directions, dim=-1)
    normal = torch.where(((hits.normal * to_camera).sum(-1) < 0)[:, None], -hits.normal, hits.normal)
    light = lighting.direction
    shadow = shadow_factor(points, lighting)
    diffuse = lighting.ambient + (1.0 - lighting.ambient) * shadow * (normal @ light).clamp_min(0.0)
    index = hits.index.clamp_min(0)
    k_s = torch.tensor([m.specular for m in materials], dtype=torch.float64)[index]
    shininess = torch.tensor([m.shininess for m in materials], dtype=torch.float64)[index]
    half = torch.nn.functional.normalize(to_camera + light, dim=-1)
    highlight = k_s * shadow * (normal * half).sum(-1).clamp_min(0.0).pow(shininess) * (normal @ light > 0)
    radiance = (albedo * diffuse[:, None] + highlight[:, None]) * lighting.colour
    radiance = torch.where(hit[:, None], radiance, torch.zeros_like(radiance))
    return radiance.to(torch.float32).T.reshape(3, height, width)
