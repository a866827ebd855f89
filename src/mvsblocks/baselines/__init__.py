"""Classical baselines with no learned weights, built from the library's blocks.

:func:`plane_sweep` is the reference "no-learning plane sweep" (variance, 5×5 box, winner-take-all).
:func:`classical_plane_sweep` is a stronger one: ZNCC, census or variance matching costs, box or
guided-filter aggregation, and parabolic sub-plane refinement, streamed over depth chunks.
:func:`match_confidence` scores any depth map (a network's) with the sweep's evidence: its matching cost
against the range's mean cost.
"""

from mvsblocks.baselines.classical import (
    AGGREGATIONS,
    ClassicalPlaneSweep,
    PlaneSweepResult,
    classical_plane_sweep,
    validate_sweep_options,
)
from mvsblocks.baselines.filters import GuidedFilter, box_filter, guided_filter, masked_box_filter
from mvsblocks.baselines.match_check import match_confidence
from mvsblocks.baselines.matching import census_distance, census_transform, zncc
from mvsblocks.baselines.plane_sweep import plane_sweep
from mvsblocks.baselines.sweep_costs import COSTS, matching_cost_volume

__all__ = [
    "AGGREGATIONS",
    "COSTS",
    "ClassicalPlaneSweep",
    "GuidedFilter",
    "PlaneSweepResult",
    "box_filter",
    "census_distance",
    "census_transform",
    "classical_plane_sweep",
    "guided_filter",
    "masked_box_filter",
    "match_confidence",
    "matching_cost_volume",
    "plane_sweep",
    "validate_sweep_options",
    "zncc",
]
