"""Render analytic scenes into images, exact depth maps and hit masks by vectorised ray casting.

Convention:
    - ``intrinsics`` ``K (V, 3, 3)`` at the ``height × width`` resolution, ``extrinsics`` world→camera
      ``(V, 4, 4)``, OpenCV axes (+x right, +y down, +z forward), view 0 is the reference.
    - Pixel ``(u, v)`` (integer centres) is the ray through ``K^-1 [u, v, 1]``. A low-resolution stage is
      rendered exactly by passing ``scale_intrinsics(K, s, mode="stride")`` and the stage size: its
      pixel ``i`` is full-resolution pixel ``i / s``.
    - Depth is camera z of the closest hit in front of the camera (``0`` where nothing is hit); the
      mask is True where something is hit. Geometry is computed in float64, outputs are float32.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import NamedTuple, Optional, Union

import torch

from mvsblocks.synthetic.primitives import Plane, Primitive, as_vector
from mvsblocks.synthetic.raycast import Hits, RayBundle, camera_rays, closest_hit, surface_footprint
from mvsblocks.synthetic.scene import Scene
from mvsblocks.synthetic.textures import Texture, make_texture
from mvsblocks.validation import check_choice, check_dim_size, check_positive_int, check_shape

__all__ = [
    "DEFAULT_LIGHT_DIRECTION",
    "DEFAULT_WAVELENGTH_PX",
    "RenderedViews",
    "ViewHits",
    "cast_views",
    "render_depth",
    "render_plane_views",
    "render_scene",
]

logger = logging.getLogger(__name__)

_CHUNK = 1 << 15  # rays per intersection chunk (keeps float64 temporaries cache-sized)

DEFAULT_WAVELENGTH_PX = 6.0  # default shortest texture wavelength, in pixel footprints
DEFAULT_LIGHT_DIRECTION = (0.3, -0.6, -1.0)  # towards the light: up (-y) and towards the cameras (-z)


class RenderedViews(NamedTuple):
    """Rendered views.

    Attributes:
        images: ``(V, 3, H, W)`` float32 in ``[0, 1]`` (0 where nothing is hit).
        depth: ``(V, H, W)`` float32 exact camera z of the closest hit (0 where nothing is hit).
        mask: ``(V, H, W)`` bool, True where a surface is hit in front of the camera.
    """

    images: torch.Tensor
    depth: torch.Tensor
    mask: torch.Tensor


class ViewHits(NamedTuple):
    """One view's rays and their closest hits (see :func:`cast_views`)."""

    rays: RayBundle
    hits: Hits


def _validate_cameras(intrinsics: torch.Tensor, extrinsics: torch.Tensor, height: int, width: int) -> None:
    check_shape(intrinsics, "intrinsics", ["V", "3", "3"])
    check_shape(extrinsics, "extrinsics", ["V", "4", "4"])
    check_dim_size(extrinsics, "extrinsics", 0, intrinsics.shape[0], "V", "intrinsics")
    check_positive_int(height, "height")
    check_positive_int(width, "width")


def _as_primitives(scene: Union[Scene, Sequence[Primitive]]) -> tuple[Primitive, ...]:
    return scene.primitives if isinstance(scene, Scene) else Scene(tuple(scene)).primitives


def cast_views(
    primitives: Sequence[Primitive],
    intrinsics: torch.Tensor,
    extrinsics: torch.Tensor,
    height: int,
    width: int,
) -> list[ViewHits]:
    """Ray cast every view: ``[ViewHits(rays, hits), ...]`` with the closest hit of each pixel's ray."""
    out = []
    for view in range(intrinsics.shape[0]):
        rays = camera_rays(intrinsics[view], extrinsics[view], height, width)
        chunks = [
            closest_hit([prim.intersect(rays.origin, rays.directions[start : start + _CHUNK]) for prim in primitives])
            for start in range(0, rays.directions.shape[0], _CHUNK)
        ]
        hits = Hits(*(torch.cat(parts, dim=0) for parts in zip(*chunks)))
        out.append(ViewHits(rays, hits))
    return out


def _lambert(rays: RayBundle, normal: torch.Tensor, light: torch.Tensor, ambient: float) -> torch.Tensor:
    """``ambient + (1 - ambient) max(0, n·l)`` with ``n`` flipped to face the camera, ``(P,)``."""
    facing = torch.where(((normal * rays.directions).sum(-1) > 0)[:, None], -normal, normal)
    return ambient + (1.0 - ambient) * (facing @ light).clamp_min(0.0)


def _colour_view(
    primitives: Sequence[Primitive],
    view: ViewHits,
    light: Optional[torch.Tensor],
    ambient: float,
    antialias: bool,
) -> torch.Tensor:
    """RGB ``(3, H, W)`` float32 of one cast view."""
    rays, hits = view
    height, width = rays.size
    rgb = torch.zeros(height * width, 3, dtype=torch.float32)
    footprint = surface_footprint(rays, hits.depth, hits.normal) if antialias else None
    for index, prim in enumerate(primitives):
        select = (hits.index == index).nonzero().squeeze(-1)
        if select.numel() == 0:
            continue
        points = rays.origin + hits.depth[select, None] * rays.directions[select]
        rgb[select] = prim.texture(points, None if footprint is None else footprint[select])
    if light is not None:
        rgb = rgb * _lambert(rays, hits.normal, light, ambient).to(torch.float32)[:, None]
    return rgb.clamp_(0.0, 1.0).T.reshape(3, height, width)


def _stack(
    views: Sequence[ViewHits], colours: Optional[Sequence[torch.Tensor]], height: int, width: int
) -> RenderedViews:
    depth = torch.stack([v.hits.depth.reshape(height, width) for v in views], dim=0)
    mask = torch.isfinite(depth)
    depth = torch.where(mask, depth, torch.zeros_like(depth)).to(torch.float32)
    images = torch.stack(list(colours), dim=0) if colours is not None else torch.zeros(0)
    return RenderedViews(images=images, depth=depth, mask=mask)


def render_depth(
    scene: Union[Scene, Sequence[Primitive]],
    intrinsics: torch.Tensor,
    extrinsics: torch.Tensor,
    height: int,
    width: int,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Exact depth and hit mask only (no texturing): ``(depth (V, H, W) float32, mask (V, H, W) bool)``.

    Args:
        scene: a :class:`Scene` or a sequence of primitives.
        intrinsics: ``K (V, 3, 3)`` at ``height × width`` (e.g. stride-scaled for a pyramid stage).
        extrinsics: world→camera ``(V, 4, 4)``.
        height: ``H``.
        width: ``W``.

    Convention:
        See the module docstring.

    Example:
        >>> from mvsblocks.synthetic import Plane, horizontal_rig
        >>> K, E = horizontal_rig(1, 8, 10, focal=20.0, baseline=1.0)
        >>> depth, mask = render_depth([Plane((0, 0, 300.0), (0, 0, -1.0))], K, E, 8, 10)
        >>> bool((depth == 300).all()), bool(mask.all())
        (True, True)
    """
    _validate_cameras(intrinsics, extrinsics, height, width)
    views = cast_views(_as_primitives(scene), intrinsics, extrinsics, height, width)
    out = _stack(views, None, height, width)
    return out.depth, out.mask


def render_scene(
    scene: Union[Scene, Sequence[Primitive]],
    intrinsics: torch.Tensor,
    extrinsics: torch.Tensor,
    height: int,
    width: int,
    *,
    shading: str = "lambertian",
    light_direction: Sequence[float] = DEFAULT_LIGHT_DIRECTION,
    ambient: float = 0.35,
    antialias: bool = True,
) -> RenderedViews:
    """Render every view of ``scene``: closest positive hit over all primitives, so occlusions are exact.

    Each primitive's world texture is evaluated at the hit point (analytically pre-filtered at the pixel
    footprint when ``antialias``), optionally times Lambertian shading from a fixed directional light
    (view-independent, so all views agree on a surface point's colour).

    Speed (measured on the 2-core development CPU, torch 2.13): one 640×512 view of ``random_scene(0)``
    (backdrop + 6 objects, 48-wave textures, anti-aliased, Lambertian) takes 0.23 s (best of 15,
    median 0.25 s); 15 primitives take 0.37 s. Measured with
    ``python -m timeit -s "K, E = dtu_like_rig(1, 512, 640); scene = random_scene(0)"
    "render_scene(scene, K, E, 512, 640)"``. Cost is linear in pixels × primitives (intersection) plus
    pixels × waves (texture). Rendering runs on the CPU; outputs are CPU tensors.

    Args:
        scene: a :class:`Scene` or a sequence of primitives.
        intrinsics: ``K (V, 3, 3)`` at ``height × width``.
        extrinsics: world→camera ``(V, 4, 4)``.
        height: ``H``.
        width: ``W``.
        shading: ``"lambertian"`` or ``"none"`` (pure albedo).
        light_direction: world direction towards the light ``(3,)`` (normalised here).
        ambient: ambient term in ``[0, 1]``; a surface facing away from the light has ``ambient × albedo``.
        antialias: pre-filter textures at each pixel's footprint (Gaussian, σ = 0.5 px).

    Returns:
        :class:`RenderedViews` with ``images (V, 3, H, W)``, ``depth (V, H, W)``, ``mask (V, H, W)``.

    Convention:
        See the module docstring: integer pixel centres, depth = camera z, OpenCV axes.

    Example:
        >>> from mvsblocks.synthetic import dtu_like_rig, random_scene
        >>> K, E = dtu_like_rig(2, 32, 40, seed=0)
        >>> out = render_scene(random_scene(0), K, E, 32, 40)
        >>> out.images.shape, out.depth.shape, bool(out.mask.all())
        (torch.Size([2, 3, 32, 40]), torch.Size([2, 32, 40]), True)
    """
    _validate_cameras(intrinsics, extrinsics, height, width)
    check_choice(shading, "shading", ("lambertian", "none"))
    if not 0.0 <= ambient <= 1.0:
        raise ValueError(f"`ambient` must be in [0, 1], got {ambient!r}")
    light = None
    if shading == "lambertian":
        light = torch.as_tensor(light_direction, dtype=torch.float64)
        check_shape(light, "light_direction", ["3"])
        if float(light.norm()) == 0.0:
            raise ValueError("`light_direction` must be non-zero")
        light = light / light.norm()
    primitives = _as_primitives(scene)
    views = cast_views(primitives, intrinsics, extrinsics, height, width)
    colours = [_colour_view(primitives, view, light, ambient, antialias) for view in views]
    return _stack(views, colours, height, width)


def _auto_texture_scale(views: Sequence[ViewHits], intrinsics: torch.Tensor) -> float:
    """``DEFAULT_WAVELENGTH_PX`` pixel footprints (median hit depth / focal) of the finest view."""
    footprints = []
    for view, K in zip(views, intrinsics):
        depth = view.hits.depth[torch.isfinite(view.hits.depth)]
        if depth.numel():
            footprints.append(float(depth.median()) / float(K[:2, :2].diagonal().max()))
    if not footprints:
        logger.warning("the plane is not visible in any view; using texture scale 1.0")
        return 1.0
    return DEFAULT_WAVELENGTH_PX * min(footprints)


def render_plane_views(
    intrinsics: torch.Tensor,
    extrinsics: torch.Tensor,
    height: int,
    width: int,
    plane_point: torch.Tensor,
    plane_normal: torch.Tensor,
    *,
    texture: Optional[Texture] = None,
    seed: int = 0,
    texture_scale: Optional[float] = None,
    contrast: float = 1.0,
    antialias: bool = True,
) -> RenderedViews:
    """Render an infinite textured plane in every view by exact analytic ray/plane intersection.

    Args:
        intrinsics: ``K (V, 3, 3)`` at ``height × width``.
        extrinsics: world→camera ``(V, 4, 4)``.
        height: ``H``.
        width: ``W``.
        plane_point: a point of the plane ``(3,)``, world coordinates.
        plane_normal: the plane normal ``(3,)`` (any length > 0).
        texture: the plane's world texture; if ``None``, ``make_texture(seed, scale=texture_scale,
            contrast=contrast)``.
        seed: texture seed (used only when ``texture`` is ``None``).
        texture_scale: shortest wavelength (scene units); if ``None``, 6 pixel footprints
            (median hit depth / focal) of the finest view, so the texture is well sampled everywhere.
        contrast: texture contrast in ``[0, 1]`` (used only when ``texture`` is ``None``).
        antialias: pre-filter the texture at each pixel's footprint.

    Returns:
        :class:`RenderedViews`; ``depth`` is the exact camera z of the ray/plane hit, ``mask`` is True
        where the hit lies in front of the camera. No shading (pure albedo).

    Convention:
        See the module docstring. A fronto-parallel plane ``z = Z`` seen by
        :func:`~mvsblocks.synthetic.rigs.horizontal_rig` has depth ``Z + distance`` everywhere, and
        view ``i`` is the reference shifted by ``i·f·b / (Z + distance)`` pixels to the left.

    Example:
        >>> from mvsblocks.synthetic import horizontal_rig
        >>> K, E = horizontal_rig(2, 32, 40, focal=50.0, baseline=10.0)
        >>> out = render_plane_views(K, E, 32, 40, torch.tensor([0, 0, 500.0]), torch.tensor([0, 0, 1.0]))
        >>> bool((out.depth == 500).all()), out.images.shape
        (True, torch.Size([2, 3, 32, 40]))
    """
    _validate_cameras(intrinsics, extrinsics, height, width)
    point, normal = as_vector(plane_point, "plane_point"), as_vector(plane_normal, "plane_normal")
    if float(normal.norm()) < 1e-12:
        raise ValueError(f"`plane_normal` must be a non-zero (3,) vector, got {normal.tolist()}")
    plane = Plane(point, normal)
    views = cast_views([plane], intrinsics, extrinsics, height, width)
    if texture is None:
        scale = _auto_texture_scale(views, intrinsics) if texture_scale is None else texture_scale
        texture = make_texture(seed, scale=scale, contrast=contrast)
    plane = Plane(plane.point, plane.normal, texture)
    colours = [_colour_view([plane], view, None, 0.0, antialias) for view in views]
    return _stack(views, colours, height, width)
