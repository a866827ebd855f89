"""Cost volumes: the variances (plain, visible-view, view-weighted) and group-wise correlation over any views."""

from mvsblocks.cost.aggregation import groupwise_correlation, variance_aggregation, visible_variance_aggregation
from mvsblocks.cost.fused import can_fuse_first_block, fused_cost_volume_block
from mvsblocks.cost.module import CostVolume
from mvsblocks.cost.variance_function import VarianceCostFunction, variance_cost_volume_autograd
from mvsblocks.cost.volume import (
    AGGREGATIONS,
    PER_CHANNEL_AGGREGATIONS,
    PreparedCostVolume,
    cost_volume,
    prepare_cost_volume,
    validate_cost_inputs,
)
from mvsblocks.cost.weighted_variance import VIEW_TEMPERATURE, view_weighted_variance_aggregation

__all__ = [
    "AGGREGATIONS",
    "PER_CHANNEL_AGGREGATIONS",
    "VIEW_TEMPERATURE",
    "CostVolume",
    "PreparedCostVolume",
    "VarianceCostFunction",
    "can_fuse_first_block",
    "cost_volume",
    "fused_cost_volume_block",
    "groupwise_correlation",
    "prepare_cost_volume",
    "validate_cost_inputs",
    "variance_aggregation",
    "variance_cost_volume_autograd",
    "view_weighted_variance_aggregation",
    "visible_variance_aggregation",
]
