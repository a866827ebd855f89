"""From depth maps to a point cloud: consistency filtering and fusion.

:func:`fuse_depth_maps` re-derives the official DDR-Net/CasMVSNet fusion (photometric confidence and
multi-view geometric consistency, then depth averaging), streaming over the views, into a
:class:`mvsblocks.io.PointCloud` (written and read by :func:`mvsblocks.io.write_ply` / :func:`~mvsblocks.io.read_ply`).
"""

from mvsblocks.fusion.config import FusionConfig
from mvsblocks.fusion.consistency import Consistency, consistent_depths, geometric_consistency, valid_depth
from mvsblocks.fusion.fuse import (
    FilterCounts,
    FusionResult,
    FusionView,
    check_pairs,
    check_view,
    fuse_and_count,
    fuse_depth_maps,
    fuse_view,
    fuse_views,
)
from mvsblocks.fusion.normals import depth_normals

__all__ = [
    "Consistency",
    "FilterCounts",
    "FusionConfig",
    "FusionResult",
    "FusionView",
    "check_pairs",
    "check_view",
    "consistent_depths",
    "depth_normals",
    "fuse_and_count",
    "fuse_depth_maps",
    "fuse_view",
    "fuse_views",
    "geometric_consistency",
    "valid_depth",
]
