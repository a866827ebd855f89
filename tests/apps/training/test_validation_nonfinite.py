"""Validation counts non-finite predictions instead of hiding them, and still reports the finite MAE."""

from __future__ import annotations

import pytest
import torch
from torch.utils.data import DataLoader

from mvsblocks.apps.training.distributed import DistContext
from mvsblocks.apps.training.validation import validate
from mvsblocks.metrics import depth_errors
from mvsblocks.models import DDRNet, DDRNetConfig
from mvsblocks.synthetic import SyntheticMVSDataset

pytestmark = pytest.mark.usefixtures("one_thread")


class _PoisonOnePixel(torch.nn.Module):
    """The wrapped model with a NaN final depth at pixel (0, 0) of every item."""

    def __init__(self, model: DDRNet) -> None:
        super().__init__()
        self.model = model
        self.config = model.config

    def forward(self, *args):
        out = self.model(*args)
        depth = out.stages[-1].depth.clone()
        depth[:, 0, 0] = float("nan")
        return type(out)((*out.stages[:-1], out.stages[-1].replace(depth=depth)))


def test_a_nan_prediction_is_counted_and_the_finite_mae_is_the_pooled_one():
    torch.manual_seed(0)
    model = DDRNet(DDRNetConfig(num_hypotheses=(16, 8, 8))).eval()
    data = SyntheticMVSDataset(2, seed=5, num_views=2, height=32, width=64, num_depth=32)
    ctx = DistContext(0, 1, 0, torch.device("cpu"))
    poisoned = _PoisonOnePixel(model).eval()  # validate() restores the mode it found
    metrics = validate(poisoned, model.loss(), DataLoader(data, batch_size=1), ctx)
    # the oracle: pooled over pixels, the NaN pixel excluded, from the metrics function item by item
    abs_sum, finite, nonfinite = 0.0, 0, 0
    with torch.no_grad():
        for item in DataLoader(data, batch_size=1):
            out = poisoned(item["imgs"], item["proj_matrices"], item["depth_values"])
            e = depth_errors(out.depth[0], item["depth"]["stage3"][0], item["mask"]["stage3"][0])
            abs_sum += e.finite_mae * (e.count - e.nonfinite)
            finite += e.count - e.nonfinite
            nonfinite += e.nonfinite
    valid_corners = sum(bool(item["mask"]["stage3"][0, 0, 0]) for item in DataLoader(data, batch_size=1))
    assert metrics["nonfinite"] == nonfinite == valid_corners
    assert metrics["mae"] == (float("inf") if nonfinite else pytest.approx(abs_sum / finite))
    assert metrics["finite_mae"] == pytest.approx(abs_sum / finite)
