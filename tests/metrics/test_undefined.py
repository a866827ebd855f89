"""Undefined is not perfect: a metric over an empty set is NaN (JSON null, listed as "undefined"), never 0.

Oracles: the definitions (a mean or a share over no element is 0 / 0), and the kept invariant that a
non-finite prediction is an error (``+inf``), not undefined.
"""

import json
import math

import numpy as np
import pytest
import torch

from mvsblocks.apps.evaluation import evaluate_cloud, evaluate_depth_maps, json_ready
from mvsblocks.io import write_pfm
from mvsblocks.metrics import depth_errors, dtu_metrics, fscore, range_stats, tolerance_errors

POINTS = torch.tensor([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]], dtype=torch.float64)
EMPTY = torch.zeros(0, 3, dtype=torch.float64)


def test_an_empty_prediction_has_no_accuracy_and_an_empty_gt_no_completeness():
    empty_pred = dtu_metrics(EMPTY, POINTS, density=0.0)
    assert math.isnan(empty_pred.accuracy) and math.isnan(empty_pred.overall)
    assert empty_pred.completeness == math.inf  # every GT point is infinitely far from no prediction
    empty_gt = dtu_metrics(POINTS, EMPTY, density=0.0)
    assert math.isnan(empty_gt.completeness) and math.isnan(empty_gt.overall)
    assert empty_gt.accuracy == math.inf
    both = dtu_metrics(EMPTY, EMPTY, density=0.0)
    assert math.isnan(both.accuracy) and math.isnan(both.completeness) and math.isnan(both.overall)


def test_non_finite_predictions_stay_errors_not_undefined():
    only_nan = dtu_metrics(torch.full((2, 3), math.nan, dtype=torch.float64), POINTS, density=0.0)
    assert only_nan.accuracy == math.inf and only_nan.num_pred == 2 and only_nan.nonfinite == 2
    e = depth_errors(torch.full((4,), math.nan), torch.ones(4), torch.ones(4))
    assert e.mae == math.inf and e.median == math.inf and e.within == (0.0, 0.0, 0.0) and e.nonfinite == 4


def test_an_all_nan_depth_map_has_no_finite_mae():
    e = depth_errors(torch.full((2, 2), math.nan), torch.ones(2, 2), torch.ones(2, 2))
    assert math.isnan(e.finite_mae) and math.isnan(e.finite_rmse) and e.count == 4


def test_no_valid_pixel_gives_undefined_depth_range_and_tolerance_metrics():
    e = depth_errors(torch.ones(3), torch.zeros(3), torch.ones(3))  # GT 0: no valid pixel
    assert e.count == 0 and all(math.isnan(v) for v in (e.mae, e.rmse, e.median, e.finite_mae, *e.within))
    stats = range_stats(torch.zeros(2), torch.ones(2), torch.ones(2), torch.zeros(2))
    assert stats.count == 0 and math.isnan(stats.coverage) and math.isnan(stats.mean_length)
    assert math.isnan(stats.finite_mean_length)
    tol = tolerance_errors(torch.ones(2), torch.ones(2), torch.zeros(2, dtype=torch.bool), torch.ones(2))
    assert tol.count == 0 and all(math.isnan(v) for v in (tol.relative_mae, tol.mae, *tol.bad))


def test_fscore_of_empty_sets():
    no_pred = fscore(EMPTY, POINTS, 0.5)
    assert math.isnan(no_pred.precision) and no_pred.recall == 0.0 and no_pred.fscore == 0.0
    no_gt = fscore(POINTS, EMPTY, 0.5)
    assert no_gt.precision == 0.0 and math.isnan(no_gt.recall) and no_gt.fscore == 0.0
    assert all(math.isnan(v) for v in fscore(EMPTY, EMPTY, 0.5)[:3])


def test_json_lists_undefined_fields_apart_from_infinite_ones():
    ready = json_ready({"a": math.nan, "b": math.inf, "c": (0.5, math.nan), "d": 1})
    assert ready == {
        "a": None,
        "b": None,
        "c": [0.5, None],
        "d": 1,
        "nonfinite": ["a", "b", "c"],
        "undefined": ["a", "c"],
    }
    json.dumps(ready, allow_nan=False)


def test_evaluate_writes_null_for_an_empty_cloud_and_an_all_nan_map(tmp_path):
    result = evaluate_cloud(EMPTY, POINTS, density=0.0)
    assert result["dtu"]["accuracy"] is None and "accuracy" in result["dtu"]["undefined"]
    assert result["fscore"]["precision"] is None and result["fscore"]["fscore"] == 0.0
    assert evaluate_cloud(POINTS, EMPTY, density=0.0)["dtu"]["completeness"] is None
    write_pfm(tmp_path / "pred" / "a.pfm", np.full((2, 2), np.nan))
    write_pfm(tmp_path / "gt" / "a.pfm", np.ones((2, 2)))
    depth = evaluate_depth_maps(tmp_path / "pred", tmp_path / "gt")
    view = depth["views"]["a"]
    assert view["finite_mae"] is None and "finite_mae" in view["undefined"] and view["mae"] is None
    assert "mae" not in view["undefined"]  # infinite (an error), not undefined
    json.dumps(depth, allow_nan=False)


@pytest.mark.parametrize("backend", ["kdtree", "torch"])
def test_an_observation_mask_that_keeps_nothing_leaves_accuracy_undefined(backend):
    from mvsblocks.metrics import ObservationMask

    mask = ObservationMask(np.zeros((2, 2, 2), bool), np.array([[0.0, 0, 0], [1, 1, 1]]), 1.0)
    result = dtu_metrics(POINTS, POINTS, density=0.0, observation_mask=mask, backend=backend)
    assert result.num_pred == 0 and math.isnan(result.accuracy) and result.completeness == 0.0
