"""Metrics: depth errors and depth-range coverage."""

from mvsblocks.metrics.depth import DepthErrors, RangeStats, depth_errors, range_stats

__all__ = ["DepthErrors", "RangeStats", "depth_errors", "range_stats"]
