"""Cost volumes: variance and group-wise correlation aggregation over any number of views."""

from mvsblocks.cost.aggregation import groupwise_correlation, variance_aggregation
from mvsblocks.cost.volume import AGGREGATIONS, CostVolume, cost_volume

__all__ = ["AGGREGATIONS", "CostVolume", "cost_volume", "groupwise_correlation", "variance_aggregation"]
