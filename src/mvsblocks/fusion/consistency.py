"""Multi-view geometric consistency of depth maps (the check of the official DDR-Net/CasMVSNet fusion).

A reference pixel ``p`` with depth ``d`` is lifted to the world point ``X``, projected into a source
view at ``q``; the source depth ``d_src(q)`` is read there (bilinear, pixel centres at integers) and the
source point ``X' = lift_src(q, d_src(q))`` is projected back into the reference at ``p'`` with depth
``d'``. The source agrees with the reference when ``|p' - p| < pixel_threshold`` and
``|d' - d| / d < depth_threshold``.

The maps between the two images are ``src_P_ref = P_src @ inv(P_ref)`` and its inverse, composed in
float64 from the projection matrices ``P = pad(K) @ E`` (:func:`mvsblocks.geometry.projection_matrices`,
which also validates the cameras) and applied to ``[u d, v d, d, 1]`` elementwise in the depth's dtype.

Convention:
    Depth is camera z; ``0`` or non-finite means no depth. ``K (3, 3)`` at the map's resolution with
    integer pixel centres; extrinsics world→camera ``(4, 4)``. The bilinear read uses only valid source
    depths: a sample whose contributing neighbours (non-zero weight) are not all valid, or that falls
    outside the source image, is inconsistent. (The official ``cv2.remap`` blends in zeros there, which
    the depth test then usually rejects.)
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from kornia.geometry import create_meshgrid

from mvsblocks.geometry import projection_matrices
from mvsblocks.validation import check_floating, check_shape

__all__ = ["Consistency", "consistent_depths", "geometric_consistency", "valid_depth"]

_FULL_WEIGHT = 1.0 - 1e-4  # bilinear weight of valid neighbours that counts as "all valid"


class Consistency(NamedTuple):
    """Result of :func:`geometric_consistency` / :func:`consistent_depths`.

    Attributes:
        mask: bool, True where the source view is consistent (``(H, W)`` or ``(N,)``).
        depth: the reprojected source depth ``d'`` where consistent, 0 elsewhere (same shape).
    """

    mask: torch.Tensor
    depth: torch.Tensor


def valid_depth(depth: torch.Tensor) -> torch.Tensor:
    """Bool mask of usable depth: finite and > 0 (any shape)."""
    return torch.isfinite(depth) & (depth > 0)


def _sample_depth(depth: torch.Tensor, uv: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Bilinear depth ``(N,)`` at pixels ``uv (N, 2)`` of ``depth (H, W)``, and whether it is fully valid."""
    H, W = depth.shape
    valid = valid_depth(depth)
    maps = torch.stack([torch.where(valid, depth, torch.zeros_like(depth)), valid.to(depth.dtype)])
    scale = torch.tensor([2.0 / max(W - 1, 1), 2.0 / max(H - 1, 1)], dtype=uv.dtype, device=uv.device)
    grid = (uv * scale - 1.0).to(depth.dtype).view(1, 1, -1, 2)
    sampled = F.grid_sample(maps[None], grid, mode="bilinear", padding_mode="zeros", align_corners=True)[0, :, 0]
    return sampled[0], sampled[1] > _FULL_WEIGHT


def _pixel_map(
    to_P_from: list[list[float]], u: torch.Tensor, v: torch.Tensor, depth: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(u', v', z')`` of pixels ``(u, v)`` at ``depth`` under ``to_P_from`` (``[u d, v d, d, 1]`` → target)."""
    (a, b, c, d), (e, f, g, h), (i, j, k, m) = to_P_from[:3]
    z = depth * (i * u + j * v + k) + m
    safe = torch.where(z > 0, z, torch.ones_like(z))
    return (depth * (a * u + b * v + c) + d) / safe, (depth * (e * u + f * v + g) + h) / safe, z


def _relative_projections(
    ref_intrinsics: torch.Tensor,
    ref_extrinsics: torch.Tensor,
    src_intrinsics: torch.Tensor,
    src_extrinsics: torch.Tensor,
) -> tuple[list[list[float]], list[list[float]]]:
    """``src_P_ref = P_src @ inv(P_ref)`` and its inverse in float64 (the cameras are validated here)."""
    K = torch.stack([ref_intrinsics, src_intrinsics]).detach().cpu().double()
    E = torch.stack([ref_extrinsics, src_extrinsics]).detach().cpu().double()
    P = projection_matrices(K, E)
    src_P_ref = P[1] @ torch.linalg.inv(P[0])
    return src_P_ref.tolist(), torch.linalg.inv(src_P_ref).tolist()


def consistent_depths(
    pixels: torch.Tensor,
    depth: torch.Tensor,
    ref_intrinsics: torch.Tensor,
    ref_extrinsics: torch.Tensor,
    src_depth: torch.Tensor,
    src_intrinsics: torch.Tensor,
    src_extrinsics: torch.Tensor,
    pixel_threshold: float = 1.0,
    depth_threshold: float = 0.01,
) -> Consistency:
    """Consistency of a source depth map with chosen reference pixels.

    Args:
        pixels: ``(N, 2)`` reference pixel coordinates ``(u, v)``.
        depth: ``(N,)`` their reference depths (invalid ones are inconsistent).
        ref_intrinsics: ``K (3, 3)`` of the reference.
        ref_extrinsics: world→camera ``(4, 4)`` of the reference.
        src_depth: ``(H, W)`` source depth map.
        src_intrinsics: ``K (3, 3)`` of the source at ``(H, W)``.
        src_extrinsics: world→camera ``(4, 4)`` of the source.
        pixel_threshold: reprojection error bound (pixels, strict).
        depth_threshold: relative depth difference bound (strict).

    Returns:
        :class:`Consistency` with ``(N,)`` mask and reprojected depth.

    Example:
        >>> K, E = torch.tensor([[10.0, 0, 2], [0, 10, 2], [0, 0, 1]]), torch.eye(4)
        >>> out = consistent_depths(torch.tensor([[2.0, 2.0]]), torch.tensor([5.0]), K, E,
        ...                         torch.full((5, 5), 5.0), K, E)
        >>> out.mask.tolist(), out.depth.tolist()
        ([True], [5.0])
    """
    check_shape(pixels, "pixels", ["N", "2"])
    check_shape(depth, "depth", [str(pixels.shape[0])])
    check_shape(src_depth, "src_depth", ["H", "W"])
    for name, x in (("pixels", pixels), ("depth", depth), ("src_depth", src_depth)):
        check_floating(x, name)
    check_shape(ref_intrinsics, "ref_intrinsics", ["3", "3"])
    check_shape(src_intrinsics, "src_intrinsics", ["3", "3"])
    check_shape(ref_extrinsics, "ref_extrinsics", ["4", "4"])
    check_shape(src_extrinsics, "src_extrinsics", ["4", "4"])
    src_P_ref, ref_P_src = _relative_projections(ref_intrinsics, ref_extrinsics, src_intrinsics, src_extrinsics)
    dtype = depth.dtype
    u, v = pixels.to(dtype).unbind(-1)
    ok = valid_depth(depth)
    safe = torch.where(ok, depth, torch.ones_like(depth))
    u_src, v_src, z_src = _pixel_map(src_P_ref, u, v, safe)
    sampled, full = _sample_depth(src_depth.to(device=depth.device, dtype=dtype), torch.stack([u_src, v_src], -1))
    ok &= (z_src > 0) & full & (sampled > 0)
    u_ref, v_ref, z_ref = _pixel_map(ref_P_src, u_src, v_src, torch.where(ok, sampled, torch.ones_like(sampled)))
    error = torch.hypot(u_ref - u, v_ref - v)
    relative = (z_ref - safe).abs() / safe
    mask = ok & (z_ref > 0) & (error < pixel_threshold) & (relative < depth_threshold)
    return Consistency(mask, torch.where(mask, z_ref, torch.zeros_like(safe)))


def geometric_consistency(
    ref_depth: torch.Tensor,
    ref_intrinsics: torch.Tensor,
    ref_extrinsics: torch.Tensor,
    src_depth: torch.Tensor,
    src_intrinsics: torch.Tensor,
    src_extrinsics: torch.Tensor,
    pixel_threshold: float = 1.0,
    depth_threshold: float = 0.01,
) -> Consistency:
    """Per-pixel consistency of a source depth map with a whole reference depth map.

    Args:
        ref_depth: ``(H, W)`` reference depth.
        ref_intrinsics: ``K (3, 3)`` at ``(H, W)``.
        ref_extrinsics: world→camera ``(4, 4)``.
        src_depth: ``(H', W')`` source depth.
        src_intrinsics: ``K (3, 3)`` at ``(H', W')``.
        src_extrinsics: world→camera ``(4, 4)``.
        pixel_threshold: reprojection error bound (pixels, strict).
        depth_threshold: relative depth difference bound (strict).

    Returns:
        :class:`Consistency` with ``(H, W)`` mask and reprojected depth.

    Convention:
        See the module docstring.

    Example:
        >>> K = torch.tensor([[20.0, 0, 3.5], [0, 20, 2.5], [0, 0, 1]])
        >>> E_src = torch.eye(4); E_src[0, 3] = -1.0  # camera 1 unit to the right
        >>> plane = torch.full((6, 8), 10.0)
        >>> out = geometric_consistency(plane, K, torch.eye(4), plane, K, E_src)
        >>> out.mask.sum(dim=1).tolist()  # 2 columns leave the source image (shift f b / z = 2 px)
        [6, 6, 6, 6, 6, 6]
    """
    check_shape(ref_depth, "ref_depth", ["H", "W"])
    check_floating(ref_depth, "ref_depth")
    H, W = ref_depth.shape
    pixels = create_meshgrid(H, W, False, ref_depth.device, ref_depth.dtype).reshape(-1, 2)
    out = consistent_depths(
        pixels,
        ref_depth.reshape(-1),
        ref_intrinsics,
        ref_extrinsics,
        src_depth,
        src_intrinsics,
        src_extrinsics,
        pixel_threshold,
        depth_threshold,
    )
    return Consistency(out.mask.view(H, W), out.depth.view(H, W))
