"""Exact, vectorised ray casting against analytic primitives (planes, boxes, spheres).

Convention:
    - Rays come from :func:`camera_rays`: pixel ``(u, v)`` (integer centres) has world direction
      ``d = R^T K^-1 [u, v, 1]`` from the camera centre, so its camera-space z component is 1 and the
      ray parameter ``t`` of a hit **is** its depth (camera z).
    - Intersection functions take ``origin (3,)`` and ``directions (P, 3)`` and return
      ``(t (P,), normal (P, 3))`` with ``t = inf`` where the ray misses (or hits at ``t <= near``);
      normals are unit length, in world coordinates, pointing out of the primitive (for planes:
      the given normal).
    - All geometry is computed in float64.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple, Optional

import torch

from mvsblocks.validation import check_positive_int, check_shape

__all__ = [
    "Hits",
    "RayBundle",
    "camera_rays",
    "closest_hit",
    "intersect_box",
    "intersect_plane",
    "intersect_sphere",
    "surface_footprint",
]

NEAR = 1e-6  # smallest accepted ray parameter (depth), scene units
_TINY = 1e-300


class RayBundle(NamedTuple):
    """The rays of one camera.

    Attributes:
        origin: camera centre ``(3,)`` float64, world coordinates.
        directions: ``(H*W, 3)`` float64 world directions, row-major over ``(v, u)``; camera z = 1.
        d_du: ``(3,)`` change of a direction per pixel step in ``u`` (world).
        d_dv: ``(3,)`` change of a direction per pixel step in ``v`` (world).
        size: ``(H, W)``.
    """

    origin: torch.Tensor
    directions: torch.Tensor
    d_du: torch.Tensor
    d_dv: torch.Tensor
    size: tuple[int, int]


class Hits(NamedTuple):
    """Closest hits of a ray bundle.

    Attributes:
        depth: ``(P,)`` float64 ray parameter = camera z; ``inf`` where nothing was hit.
        normal: ``(P, 3)`` float64 unit world normals (zeros where nothing was hit).
        index: ``(P,)`` long, index of the hit primitive, ``-1`` where nothing was hit.
    """

    depth: torch.Tensor
    normal: torch.Tensor
    index: torch.Tensor


def camera_rays(intrinsics: torch.Tensor, extrinsics: torch.Tensor, height: int, width: int) -> RayBundle:
    """World rays through every integer pixel centre of one camera.

    Args:
        intrinsics: ``K (3, 3)`` at the ``height × width`` resolution.
        extrinsics: world→camera ``(4, 4)``, OpenCV axes.
        height: ``H``.
        width: ``W``.

    Returns:
        A :class:`RayBundle` with ``H*W`` rays whose camera z component is 1.

    Convention:
        Pixel ``(u, v)`` is the ray through ``K^-1 [u, v, 1]``; see the module docstring.

    Example:
        >>> K = torch.tensor([[10.0, 0, 1], [0, 10, 1], [0, 0, 1]])
        >>> rays = camera_rays(K, torch.eye(4), 3, 3)
        >>> rays.directions[4].tolist()
        [0.0, 0.0, 1.0]
    """
    check_shape(intrinsics, "intrinsics", ["3", "3"])
    check_shape(extrinsics, "extrinsics", ["4", "4"])
    check_positive_int(height, "height")
    check_positive_int(width, "width")
    K_inv = torch.linalg.inv(intrinsics.detach().to(torch.float64).cpu())
    rot = extrinsics.detach().to(torch.float64).cpu()[:3, :3]
    trans = extrinsics.detach().to(torch.float64).cpu()[:3, 3]
    world_R_cam = rot.T
    v, u = torch.meshgrid(
        torch.arange(height, dtype=torch.float64), torch.arange(width, dtype=torch.float64), indexing="ij"
    )
    pixels = torch.stack([u.reshape(-1), v.reshape(-1), torch.ones(height * width, dtype=torch.float64)], dim=-1)
    cam_dirs = pixels @ K_inv.T
    cam_dirs = cam_dirs / cam_dirs[:, 2:3]  # exact camera z = 1 (K^-1 has last row (0, 0, 1) for pinholes)
    return RayBundle(
        origin=-(world_R_cam @ trans),
        directions=cam_dirs @ world_R_cam.T,
        d_du=world_R_cam @ K_inv[:, 0],
        d_dv=world_R_cam @ K_inv[:, 1],
        size=(height, width),
    )


def _miss_to_inf(t: torch.Tensor, valid: torch.Tensor, near: float) -> torch.Tensor:
    return torch.where(valid & (t > near), t, torch.full_like(t, float("inf")))


def intersect_plane(
    origin: torch.Tensor,
    directions: torch.Tensor,
    point: torch.Tensor,
    normal: torch.Tensor,
    half_extents: Optional[torch.Tensor] = None,
    axes: Optional[torch.Tensor] = None,
    near: float = NEAR,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Ray / plane (or rectangle) intersection ``t = n·(p - o) / n·d``.

    Args:
        origin: ``(3,)``.
        directions: ``(P, 3)``.
        point: a point of the plane ``(3,)`` (the rectangle's centre).
        normal: unit plane normal ``(3,)``.
        half_extents: optional ``(2,)`` half sizes along ``axes`` for a finite rectangle.
        axes: ``(2, 3)`` orthonormal in-plane axes (required with ``half_extents``).
        near: hits at ``t <= near`` are discarded.

    Returns:
        ``(t (P,), normal (P, 3))``.
    """
    denom = directions @ normal
    safe = torch.where(denom.abs() > _TINY, denom, torch.ones_like(denom))
    t = torch.dot(normal, point - origin) / safe
    valid = denom.abs() > _TINY
    if half_extents is not None:
        if axes is None:
            raise ValueError("`axes` (2, 3) is required when `half_extents` is given")
        local = (origin - point + t[:, None] * directions) @ axes.T
        valid = valid & (local.abs() <= half_extents).all(dim=-1)
    return _miss_to_inf(t, valid, near), normal.expand_as(directions)


def intersect_sphere(
    origin: torch.Tensor, directions: torch.Tensor, center: torch.Tensor, radius: float, near: float = NEAR
) -> tuple[torch.Tensor, torch.Tensor]:
    """Ray / sphere intersection, the nearest root in front of ``origin``.

    Solves ``|o + t d - c|² = r²``; returns ``(t (P,), outward normal (P, 3))``.
    """
    offset = origin - center
    a = (directions * directions).sum(dim=-1)
    b = directions @ offset
    c = torch.dot(offset, offset) - radius * radius
    disc = b * b - a * c
    root = disc.clamp_min(0.0).sqrt()
    # numerically stable pair of roots: q = -(b + sign(b) sqrt(disc)); t1 = q / a, t2 = c / q
    q = -(b + torch.where(b >= 0, root, -root))
    q_safe = torch.where(q.abs() > _TINY, q, torch.full_like(q, _TINY))
    t_a, t_b = q / a, c / q_safe
    t_lo, t_hi = torch.minimum(t_a, t_b), torch.maximum(t_a, t_b)
    t = torch.where(t_lo > near, t_lo, t_hi)
    t = _miss_to_inf(t, disc >= 0, near)
    hit = origin + torch.where(torch.isfinite(t), t, torch.zeros_like(t))[:, None] * directions
    return t, (hit - center) / radius


def intersect_box(
    origin: torch.Tensor,
    directions: torch.Tensor,
    center: torch.Tensor,
    rotation: torch.Tensor,
    half_extents: torch.Tensor,
    near: float = NEAR,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Ray / oriented box intersection by the slab method, in the box frame.

    Args:
        origin: ``(3,)``.
        directions: ``(P, 3)``.
        center: ``(3,)``.
        rotation: ``(3, 3)`` box→world rotation (its columns are the box axes in world).
        half_extents: ``(3,)`` half sizes along the box axes.
        near: hits at ``t <= near`` are discarded.

    Returns:
        ``(t (P,), outward normal (P, 3))``; from inside the box, the exit face is returned.
    """
    local_origin = rotation.T @ (origin - center)
    local_dirs = directions @ rotation
    sign = torch.where(local_dirs >= 0, 1.0, -1.0).to(local_dirs.dtype)
    safe = torch.where(local_dirs.abs() > 1e-300, local_dirs, sign * 1e-300)
    inv = 1.0 / safe
    t1 = (-half_extents - local_origin) * inv
    t2 = (half_extents - local_origin) * inv
    t_enter, enter_axis = torch.minimum(t1, t2).max(dim=-1)
    t_exit, exit_axis = torch.maximum(t1, t2).min(dim=-1)
    inside = t_enter <= near
    t = torch.where(inside, t_exit, t_enter)
    axis = torch.where(inside, exit_axis, enter_axis)
    t = _miss_to_inf(t, t_enter <= t_exit, near)
    # outward normal: against the ray when entering, along it when exiting
    face_sign = -sign.gather(-1, axis[:, None]).squeeze(-1) * torch.where(inside, -1.0, 1.0).to(sign.dtype)
    local_normal = torch.zeros_like(local_dirs)
    local_normal.scatter_(-1, axis[:, None], face_sign[:, None])
    return t, local_normal @ rotation.T


def closest_hit(intersections: Sequence[tuple[torch.Tensor, torch.Tensor]]) -> Hits:
    """Reduce per-primitive intersections ``[(t (P,), normal (P, 3)), ...]`` to the closest hit per ray.

    Example:
        >>> near = (torch.tensor([1.0, float("inf")]), torch.zeros(2, 3))
        >>> far = (torch.tensor([2.0, 3.0]), torch.ones(2, 3))
        >>> closest_hit([near, far]).index.tolist()
        [0, 1]
    """
    if not intersections:
        raise ValueError("`intersections` must hold at least one (t, normal) pair")
    depth = torch.stack([t for t, _ in intersections], dim=0)
    best, index = depth.min(dim=0)
    normals = torch.stack([n.expand(best.shape[0], 3) for _, n in intersections], dim=0)
    normal = normals.gather(0, index[None, :, None].expand(1, -1, 3)).squeeze(0)
    hit = torch.isfinite(best)
    index = torch.where(hit, index, torch.full_like(index, -1))
    normal = torch.where(hit[:, None], normal, torch.zeros_like(normal))
    return Hits(depth=best, normal=normal, index=index)


def surface_footprint(rays: RayBundle, depth: torch.Tensor, normal: torch.Tensor) -> torch.Tensor:
    """World displacement of the surface point per pixel step, ``(P, 2, 3)`` (``dX/du``, ``dX/dv``).

    For a hit ``X = o + t d`` on a surface with normal ``n`` (locally planar),
    ``dX/du = t (d_u - d (n·d_u) / (n·d))`` and likewise for ``v``. Rays that missed get zeros.
    """
    dirs = rays.directions
    n_dot_d = (dirs * normal).sum(dim=-1)
    n_dot_d = torch.where(n_dot_d.abs() > 1e-12, n_dot_d, torch.full_like(n_dot_d, 1e-12))
    t = torch.where(torch.isfinite(depth), depth, torch.zeros_like(depth))[:, None]
    out = []
    for d_step in (rays.d_du, rays.d_dv):
        along = (normal @ d_step) / n_dot_d
        out.append(t * (d_step - dirs * along[:, None]))
    return torch.stack(out, dim=1)
