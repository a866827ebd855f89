"""Metrics: depth errors, depth-range coverage (per stage), point-cloud accuracy / completeness / F-score.

An average or a share over an empty set is NaN (undefined, not perfect); an error is ``+inf``.
"""

from mvsblocks.metrics.depth import DepthErrors, RangeStats, depth_errors, range_stats
from mvsblocks.metrics.dtu_files import (
    ObservationMask,
    load_dtu_observation_mask,
    load_dtu_plane,
    points_above_plane,
    points_in_observation_mask,
)
from mvsblocks.metrics.nearest import nearest_distances
from mvsblocks.metrics.pointcloud import DTUResult, FScoreResult, downsample_points, dtu_metrics, fscore
from mvsblocks.metrics.reprojection import ToleranceErrors, reprojection_tolerance, tolerance_errors, tolerance_ms
from mvsblocks.metrics.resample import resample_to_camera
from mvsblocks.metrics.stages import hypothesis_bounds, stage_range_stats

__all__ = [
    "DTUResult",
    "DepthErrors",
    "FScoreResult",
    "ObservationMask",
    "RangeStats",
    "ToleranceErrors",
    "depth_errors",
    "downsample_points",
    "dtu_metrics",
    "fscore",
    "hypothesis_bounds",
    "load_dtu_observation_mask",
    "load_dtu_plane",
    "nearest_distances",
    "points_above_plane",
    "points_in_observation_mask",
    "range_stats",
    "reprojection_tolerance",
    "resample_to_camera",
    "stage_range_stats",
    "tolerance_errors",
    "tolerance_ms",
]
