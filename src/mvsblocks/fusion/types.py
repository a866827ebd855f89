"""The inputs and outputs of fusion: one view's maps and cameras, and a coloured point cloud."""

from __future__ import annotations

from typing import NamedTuple, Optional

import torch

from mvsblocks.validation import check_floating, check_shape

__all__ = ["FusionView", "PointCloud", "check_cloud", "empty_cloud"]


class FusionView(NamedTuple):
    """One view to fuse; its maps share one resolution ``(H, W)``.

    Attributes:
        depth: ``(H, W)`` float camera-z depth; ``0`` or non-finite means no depth.
        confidence: ``(H, W)`` photometric confidence in ``[0, 1]``.
        image: ``(3, H, W)`` float RGB in ``[0, 1]`` (the colours of the points).
        intrinsics: ``K (3, 3)`` at ``(H, W)``, integer pixel centres (library convention).
        extrinsics: world→camera ``(4, 4)``, OpenCV axes.
    """

    depth: torch.Tensor
    confidence: torch.Tensor
    image: torch.Tensor
    intrinsics: torch.Tensor
    extrinsics: torch.Tensor


class PointCloud(NamedTuple):
    """A coloured point cloud.

    Attributes:
        points: ``(N, 3)`` float32 world points.
        colors: ``(N, 3)`` uint8 RGB.
        normals: ``(N, 3)`` float32 unit normals, or ``None``.

    Example:
        >>> cloud = empty_cloud()
        >>> cloud.points.shape, cloud.colors.dtype, cloud.normals
        (torch.Size([0, 3]), torch.uint8, None)
    """

    points: torch.Tensor
    colors: torch.Tensor
    normals: Optional[torch.Tensor] = None


def empty_cloud(normals: bool = False) -> PointCloud:
    """A cloud with no points (``normals=True``: with an empty ``(0, 3)`` normal array)."""
    return PointCloud(
        torch.zeros(0, 3, dtype=torch.float32),
        torch.zeros(0, 3, dtype=torch.uint8),
        torch.zeros(0, 3, dtype=torch.float32) if normals else None,
    )


def check_cloud(cloud: PointCloud) -> None:
    """Raise ``ValueError``/``TypeError`` unless ``cloud`` holds ``(N, 3)`` points, uint8 colours and normals."""
    if not isinstance(cloud, PointCloud):
        raise TypeError(f"`cloud` must be a PointCloud, got {type(cloud).__name__}")
    check_shape(cloud.points, "cloud.points", ["N", "3"])
    check_floating(cloud.points, "cloud.points")
    check_shape(cloud.colors, "cloud.colors", [str(len(cloud.points)), "3"])
    if cloud.colors.dtype != torch.uint8:
        raise TypeError(f"`cloud.colors` must be uint8, got dtype {cloud.colors.dtype}")
    if cloud.normals is not None:
        check_shape(cloud.normals, "cloud.normals", [str(len(cloud.points)), "3"])
        check_floating(cloud.normals, "cloud.normals")
