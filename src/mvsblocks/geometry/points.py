"""Depth maps ↔ 3D points.

Convention:
    Depth is camera z in scene units; pixel centres sit at integer coordinates; extrinsics are
    world→camera ``(B, 4, 4)`` with OpenCV axes. The depth (or points), ``K`` and ``E`` are combined, so
    they must share one floating dtype and device: another one raises at the call, naming both arguments.
"""

from __future__ import annotations

import torch
from kornia.geometry import create_meshgrid
from kornia.geometry.linalg import inverse_transformation, transform_points

from mvsblocks.validation import (
    check_dim_size,
    check_floating,
    check_layout_shape,
    check_like,
    check_rules,
    check_shape,
    extrinsics_rules,
    intrinsics_rules,
)

__all__ = ["depth_to_points", "project_points"]


def _check_camera(data: torch.Tensor, name: str, intrinsics: torch.Tensor, extrinsics: torch.Tensor) -> None:
    check_layout_shape(intrinsics, "intrinsics", ["B", "3", "3"])
    check_layout_shape(extrinsics, "extrinsics", ["B", "4", "4"])
    for arg, tensor in ((name, data), ("intrinsics", intrinsics), ("extrinsics", extrinsics)):
        check_floating(tensor, arg)
    check_dim_size(intrinsics, "intrinsics", 0, data.shape[0], "B", name)
    check_dim_size(extrinsics, "extrinsics", 0, data.shape[0], "B", name)
    check_like(intrinsics, "intrinsics", data, name)
    check_like(extrinsics, "extrinsics", data, name)
    check_rules(intrinsics_rules(intrinsics) + extrinsics_rules(extrinsics))


def depth_to_points(depth: torch.Tensor, intrinsics: torch.Tensor, extrinsics: torch.Tensor) -> torch.Tensor:
    """Back-project a depth map to world points.

    Args:
        depth: ``(B, H, W)`` camera-z depth.
        intrinsics: ``K (B, 3, 3)`` at the depth map's resolution.
        extrinsics: world→camera ``(B, 4, 4)``.

    Returns:
        World points ``(B, H, W, 3)``.

    Example:
        >>> K = torch.tensor([[[10.0, 0, 1], [0, 10, 1], [0, 0, 1]]])
        >>> depth_to_points(torch.full((1, 3, 3), 2.0), K, torch.eye(4)[None])[0, 1, 1]
        tensor([0., 0., 2.])
    """
    check_shape(depth, "depth", ["B", "H", "W"])
    _check_camera(depth, "depth", intrinsics, extrinsics)
    B, H, W = depth.shape
    pixels = create_meshgrid(H, W, False, depth.device, depth.dtype).expand(B, H, W, 2)
    homogeneous = torch.cat([pixels, torch.ones_like(pixels[..., :1])], dim=-1)
    rays = torch.einsum("bij,bhwj->bhwi", torch.linalg.inv(intrinsics), homogeneous)
    cam_points = rays * depth[..., None]
    world_T_cam = inverse_transformation(extrinsics)
    return transform_points(world_T_cam, cam_points.reshape(B, H * W, 3)).reshape(B, H, W, 3)


def project_points(
    points: torch.Tensor, intrinsics: torch.Tensor, extrinsics: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Project world points into a camera.

    Args:
        points: ``(B, N, 3)`` world points.
        intrinsics: ``K (B, 3, 3)``.
        extrinsics: world→camera ``(B, 4, 4)``.

    Returns:
        ``(uv (B, N, 2), z (B, N))``: pixel coordinates (NaN-free; 0 where ``z <= 0``) and camera depth.
    """
    check_shape(points, "points", ["B", "N", "3"])
    _check_camera(points, "points", intrinsics, extrinsics)
    cam = transform_points(extrinsics, points)
    z = cam[..., 2]
    pix = torch.einsum("bij,bnj->bni", intrinsics, cam)
    safe_z = torch.where(z > 0, z, torch.ones_like(z))
    uv = torch.where((z > 0)[..., None], pix[..., :2] / safe_z[..., None], torch.zeros_like(pix[..., :2]))
    return uv, z
