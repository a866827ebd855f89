"""Cameras, projection matrices, homography warping and depth↔points conversions.

The grid internals (``homography_grid``, ``relative_projection``, ...) live in
:mod:`mvsblocks.geometry.homography_grid`, for writing a custom sweep.
"""

from mvsblocks.geometry.cameras import (
    Cameras,
    cameras_from_casmvsnet,
    cameras_from_projection_matrices,
    cameras_to_casmvsnet,
    casmvsnet_projection_matrices,
    pad_intrinsics,
    projection_matrices,
    relative_pose,
    scale_intrinsics,
    stage_cameras_from_casmvsnet,
)
from mvsblocks.geometry.homography import (
    DifferentiableHomography,
    HomographyWarpOutput,
    homography_warp,
    homography_warp_with_mask,
)
from mvsblocks.geometry.points import depth_to_points, project_points

__all__ = [
    "Cameras",
    "DifferentiableHomography",
    "HomographyWarpOutput",
    "cameras_from_casmvsnet",
    "cameras_from_projection_matrices",
    "cameras_to_casmvsnet",
    "casmvsnet_projection_matrices",
    "depth_to_points",
    "homography_warp",
    "homography_warp_with_mask",
    "pad_intrinsics",
    "project_points",
    "projection_matrices",
    "relative_pose",
    "scale_intrinsics",
    "stage_cameras_from_casmvsnet",
]
