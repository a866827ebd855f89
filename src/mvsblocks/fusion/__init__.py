"""From depth maps to a point cloud: consistency filtering, fusion and binary PLY files.

:func:`fuse_depth_maps` re-derives the official DDR-Net/CasMVSNet fusion (photometric confidence and
multi-view geometric consistency, then depth averaging), streaming over the views;
:func:`write_ply` / :func:`read_ply` write and read binary little-endian PLY point clouds.
"""

from mvsblocks.fusion.config import FusionConfig
from mvsblocks.fusion.consistency import Consistency, consistent_depths, geometric_consistency, valid_depth
from mvsblocks.fusion.fuse import (
    FilterCounts,
    FusionResult,
    check_pairs,
    check_view,
    fuse_and_count,
    fuse_depth_maps,
    fuse_view,
)
from mvsblocks.fusion.normals import depth_normals
from mvsblocks.fusion.ply import PLY_TYPES, read_ply, write_ply
from mvsblocks.fusion.types import FusionView, PointCloud, check_cloud, empty_cloud

__all__ = [
    "PLY_TYPES",
    "Consistency",
    "FilterCounts",
    "FusionConfig",
    "FusionResult",
    "FusionView",
    "PointCloud",
    "check_cloud",
    "check_pairs",
    "check_view",
    "consistent_depths",
    "depth_normals",
    "empty_cloud",
    "fuse_and_count",
    "fuse_depth_maps",
    "fuse_view",
    "geometric_consistency",
    "read_ply",
    "valid_depth",
    "write_ply",
]
