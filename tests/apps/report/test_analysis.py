"""The report's numbers: JSON conversion, range rows on hand-computed values, stage maps of a forward pass."""

from __future__ import annotations

import json
from typing import NamedTuple, Optional

import numpy as np
import pytest
import torch

from mvsblocks.apps.report import StageMaps, depth_row, json_ready, range_row, stage_maps


def test_json_ready_is_strict_json():
    value = {"a": float("nan"), "b": (1, torch.tensor(2.5), np.float32(0.5)), "c": {"d": -float("inf")}, 3: True}
    ready = json_ready(value)
    assert ready == {"a": None, "b": [1, 2.5, 0.5], "c": {"d": None}, "3": True}
    json.dumps(ready, allow_nan=False)
    with pytest.raises(TypeError, match="cannot write object"):
        json_ready({"x": object()})


def test_range_row_by_hand():
    target = torch.tensor([[1.0, 2.0, 3.0, 0.0]])  # the last pixel has no ground truth
    lo, hi = torch.tensor([[0.5, 2.5, 2.0, 0.0]]), torch.tensor([[1.5, 3.5, 6.0, 9.0]])
    row = range_row(StageMaps(target, lo, hi, target, torch.ones(1, 4, dtype=torch.bool)))
    assert row == {"coverage": 2 / 3, "mean_length": 2.0, "median_length": 1.0, "count": 3, "resolution": [1, 4]}


def test_depth_row_counts_nonfinite_as_errors():
    gt, mask = torch.full((2, 2), 5.0), torch.ones(2, 2, dtype=torch.bool)
    row = depth_row(torch.tensor([[5.0, 6.0], [float("nan"), 5.5]]), gt, mask, (0.5, 1.0))
    assert row["mae"] is None and row["nonfinite"] == 1 and row["within"] == [0.5, 0.75]


class _Stage(NamedTuple):
    depth: torch.Tensor
    hypotheses: torch.Tensor
    uncertainty: Optional[torch.Tensor] = None


def test_stage_maps_take_the_searched_range():
    hyp = torch.linspace(1, 2, 4)[None, :, None, None].expand(1, 4, 2, 3).flip(1)  # decreasing: still lo=1, hi=2
    stage = _Stage(torch.ones(1, 2, 3), hyp, torch.full((1, 2, 3), 0.7))
    (maps,) = stage_maps([stage], [torch.ones(2, 3)], [torch.ones(2, 3)])
    assert (maps.lo == 1).all() and (maps.hi == 2).all() and maps.mask.dtype == torch.bool
    assert maps.uncertainty is not None and (maps.uncertainty == 0.7).all()
    with pytest.raises(ValueError, match="2 `targets`"):
        stage_maps([stage], [torch.ones(2, 3)] * 2, [torch.ones(2, 3)])
