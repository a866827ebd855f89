"""Cameras, projection matrices, homography warping and depth↔points conversions."""

from mvsblocks.geometry.cameras import (
    Cameras,
    cameras_from_casmvsnet,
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
    warp_source_view,
)
from mvsblocks.geometry.homography_grid import (
    homogeneous_pixels,
    homography_grid,
    inside_mask,
    relative_projection,
    sampling_dtype,
)
from mvsblocks.geometry.points import depth_to_points, project_points

__all__ = [
    "Cameras",
    "DifferentiableHomography",
    "HomographyWarpOutput",
    "cameras_from_casmvsnet",
    "cameras_to_casmvsnet",
    "casmvsnet_projection_matrices",
    "depth_to_points",
    "homogeneous_pixels",
    "homography_grid",
    "homography_warp",
    "homography_warp_with_mask",
    "inside_mask",
    "pad_intrinsics",
    "project_points",
    "projection_matrices",
    "relative_pose",
    "relative_projection",
    "sampling_dtype",
    "scale_intrinsics",
    "stage_cameras_from_casmvsnet",
    "warp_source_view",
]
