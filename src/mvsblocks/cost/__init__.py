"""Cost volumes: the variances (plain, visible-view, view-weighted) and group-wise correlation over any views."""

from mvsblocks.cost.aggregation import groupwise_correlation, variance_aggregation, visible_variance_aggregation
from mvsblocks.cost.module import CostVolume
from mvsblocks.cost.volume import AGGREGATIONS, cost_volume
from mvsblocks.cost.weighted_variance import VIEW_TEMPERATURE, view_weighted_variance_aggregation

__all__ = [
    "AGGREGATIONS",
    "VIEW_TEMPERATURE",
    "CostVolume",
    "cost_volume",
    "groupwise_correlation",
    "variance_aggregation",
    "view_weighted_variance_aggregation",
    "visible_variance_aggregation",
]
