"""Cost volumes: variance and group-wise correlation aggregation over any number of views."""

from mvsblocks.cost.aggregation import groupwise_correlation, variance_aggregation
from mvsblocks.cost.fused import can_fuse_first_block, fused_cost_volume_block
from mvsblocks.cost.module import CostVolume
from mvsblocks.cost.variance_function import VarianceCostFunction, variance_cost_volume_autograd
from mvsblocks.cost.volume import (
    AGGREGATIONS,
    PreparedCostVolume,
    cost_volume,
    prepare_cost_volume,
    validate_cost_inputs,
)

__all__ = [
    "AGGREGATIONS",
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
]
