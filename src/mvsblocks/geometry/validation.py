"""The camera rules of :mod:`mvsblocks.validation.cameras`, under the path some modules still import.

Transitional: the rules live in :mod:`mvsblocks.validation` (the one validation module). This module
only re-exports them while ``models/ddrnet.py`` and ``baselines/sweep_costs.py`` import
``mvsblocks.geometry.validation``; delete it once they import :mod:`mvsblocks.validation`.
"""

from mvsblocks.validation.cameras import (
    MIN_SIZE,
    check_layout_shape,
    depth_values_rules,
    extrinsics_rules,
    hypotheses_rules,
    intrinsics_rules,
    projection_rules,
    validate_sweep_inputs,
)

__all__ = [
    "MIN_SIZE",
    "check_layout_shape",
    "depth_values_rules",
    "extrinsics_rules",
    "hypotheses_rules",
    "intrinsics_rules",
    "projection_rules",
    "validate_sweep_inputs",
]
