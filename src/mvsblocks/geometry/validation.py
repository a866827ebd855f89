"""The camera rules of :mod:`mvsblocks.validation.cameras`, under the path the warp and the cost volume import.

Transitional: the rules live in :mod:`mvsblocks.validation` (the one validation module). This module
only re-exports them while ``cost/`` and ``baselines/`` still import ``mvsblocks.geometry.validation``;
delete it once they import :mod:`mvsblocks.validation`.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch

from mvsblocks.validation.cameras import (
    MIN_SIZE,
    check_layout_shape,
    depth_values_rules,
    extrinsics_rules,
    hypotheses_rules,
    intrinsics_rules,
    projection_rules,
)
from mvsblocks.validation.cameras import validate_sweep_inputs as _validate_sweep_inputs
from mvsblocks.validation.tensors import Rule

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


def validate_sweep_inputs(
    features: tuple[str, torch.Tensor],
    projections: Mapping[str, torch.Tensor],
    hypotheses: tuple[str, torch.Tensor],
    views: bool,
    check_values: bool = True,
) -> list[Rule]:
    """:func:`mvsblocks.validation.validate_sweep_inputs`; ``check_values=False`` drops the value rules.

    The ``check_values`` argument goes with this module, once ``cost/volume.py`` stops passing it.
    """
    rules = _validate_sweep_inputs(features, projections, hypotheses, views)
    return rules if check_values else []
