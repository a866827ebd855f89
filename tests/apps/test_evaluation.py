"""evaluate_depth_maps / evaluate_cloud / run_evaluation: files on disk, hand-computed numbers, JSON."""

import json
import math

import numpy as np
import pytest
import torch

from mvsblocks.apps.evaluation import EvaluateConfig, evaluate_cloud, evaluate_depth_maps, json_ready, run_evaluation
from mvsblocks.io import PointCloud, write_mask, write_pfm, write_ply


def _cloud(points):
    points = torch.as_tensor(points, dtype=torch.float32)
    return PointCloud(points, torch.zeros(len(points), 3, dtype=torch.uint8))


def _scan(tmp_path):
    """A reconstruction (depths/) and a scan (depths/, masks/) of two 2 x 2 views and one without GT."""
    recon, scan = tmp_path / "recon", tmp_path / "scan"
    write_pfm(recon / "depths" / "00000000.pfm", np.array([[1.0, 2.0], [3.0, 4.0]]))
    write_pfm(recon / "depths" / "00000001.pfm", np.array([[10.0, 10.0], [10.0, np.inf]]))
    write_pfm(recon / "depths" / "00000002.pfm", np.ones((2, 2)))
    write_pfm(scan / "depths" / "00000000.pfm", np.array([[1.0, 3.0], [3.0, 0.0]]))  # GT 0: invalid
    write_pfm(scan / "depths" / "00000001.pfm", np.full((2, 2), 11.0))
    write_mask(scan / "masks" / "00000001.png", np.array([[True, True], [False, True]]))
    return recon, scan


def test_depth_maps_per_view_and_pooled(tmp_path):
    recon, scan = _scan(tmp_path)
    result = evaluate_depth_maps(recon, scan, thresholds=(0.5, 2.0))
    assert sorted(result["views"]) == ["00000000", "00000001"] and result["missing_gt"] == ["00000002"]
    view0 = result["views"]["00000000"]  # errors 0, 1, 0
    assert view0["mae"] == pytest.approx(1 / 3) and view0["count"] == 3 and view0["within"] == [2 / 3, 1.0]
    view1 = result["views"]["00000001"]  # errors 1, 1, inf (the masked pixel is left out)
    assert view1["mae"] is None and view1["nonfinite"] == ["mae", "rmse"] and view1["finite_mae"] == 1.0
    assert view1["nonfinite_count"] == 1  # the count of non-finite predictions is not hidden by the listing
    pooled = result["pooled"]  # errors 0, 1, 0, 1, 1, inf
    assert pooled["count"] == 6 and pooled["within"] == [2 / 6, 5 / 6] and pooled["finite_mae"] == pytest.approx(0.6)
    json.dumps(result, allow_nan=False)


def test_depth_maps_gt_at_an_integer_multiple_is_strided(tmp_path):
    write_pfm(tmp_path / "pred" / "a.pfm", np.array([[1.0, 2.0]]))
    write_pfm(tmp_path / "gt" / "a.pfm", np.array([[1.0, 9.0, 2.5, 9.0], [9.0, 9.0, 9.0, 9.0]]))
    result = evaluate_depth_maps(tmp_path / "pred", tmp_path / "gt")
    assert result["views"]["a"]["mae"] == pytest.approx(0.25)
    write_pfm(tmp_path / "gt" / "a.pfm", np.ones((3, 3)), overwrite=True)
    with pytest.raises(ValueError, match=r"a: prediction \(1, 2\) and GT \(3, 3\) differ"):
        evaluate_depth_maps(tmp_path / "pred", tmp_path / "gt")


def test_depth_maps_errors(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no .pfm depth maps"):
        evaluate_depth_maps(tmp_path / "empty", tmp_path / "empty")
    with pytest.raises(FileNotFoundError, match="`gt_dir` must be a folder"):
        evaluate_depth_maps(tmp_path / "empty", tmp_path / "nowhere")


def test_no_gt_at_all_gives_undefined_not_zeros(tmp_path):
    write_pfm(tmp_path / "pred" / "a.pfm", np.ones((2, 2)))
    (tmp_path / "gt").mkdir()
    result = evaluate_depth_maps(tmp_path / "pred", tmp_path / "gt")
    assert result["views"] == {} and result["pooled"]["count"] == 0 and result["pooled"]["mae"] is None
    assert "mae" in result["pooled"]["undefined"] and result["pooled"]["within"] == [None, None, None]
    json.dumps(result, allow_nan=False)


def test_cloud_from_ply_files_and_arrays(tmp_path):
    gt = np.stack([np.arange(10.0), np.zeros(10), np.zeros(10)], axis=1)
    write_ply(tmp_path / "pred.ply", _cloud(gt[:5]))
    write_ply(tmp_path / "gt.ply", _cloud(gt))
    for target in (tmp_path / "gt.ply", gt):
        result = evaluate_cloud(tmp_path / "pred.ply", target, tau=0.5, density=0.0)
        assert result["dtu"]["accuracy"] == 0.0 and result["dtu"]["completeness"] == pytest.approx(1.5)
        assert result["fscore"]["recall"] == 0.5 and result["fscore"]["fscore"] == pytest.approx(2 / 3)
        json.dumps(result, allow_nan=False)
    assert result["settings"] == {
        "tau": 0.5,
        "density": 0.0,
        "max_distance": 20.0,
        "observation_mask": False,
        "ground_plane": False,
    }
    with pytest.raises(TypeError, match="`gt` must be a PLY path, a PointCloud or an"):
        evaluate_cloud(gt, 3.0)


def test_an_empty_prediction_is_json_ready(tmp_path):
    write_ply(tmp_path / "empty.ply", _cloud(torch.zeros(0, 3)))
    result = evaluate_cloud(tmp_path / "empty.ply", np.eye(3))
    assert result["dtu"]["completeness"] is None and result["dtu"]["nonfinite"] == [
        "accuracy",
        "completeness",
        "overall",
    ]
    assert result["dtu"]["undefined"] == ["accuracy", "overall"]  # completeness is inf: an error, not undefined
    assert result["fscore"]["fscore"] == 0.0
    json.dumps(result, allow_nan=False)


def test_run_evaluation_writes_the_json(tmp_path):
    recon, scan = _scan(tmp_path)
    gt = np.stack([np.arange(4.0), np.zeros(4), np.zeros(4)], axis=1)
    write_ply(recon / "fused.ply", _cloud(gt))
    write_ply(tmp_path / "gt.ply", _cloud(gt))
    config = EvaluateConfig(gt_depths=str(scan), gt_cloud=str(tmp_path / "gt.ply"), tau=0.5)
    result = run_evaluation(recon, config)
    written = json.loads((recon / "metrics.json").read_text())
    assert written["cloud"]["fscore"]["fscore"] == 1.0 and written["depth"]["pooled"]["count"] == 6
    assert result["output"] == str(recon / "metrics.json")
    with pytest.raises(FileExistsError):
        run_evaluation(recon, config)
    run_evaluation(recon, EvaluateConfig(gt_cloud=str(tmp_path / "gt.ply"), force=True))
    with pytest.raises(ValueError, match="nothing to evaluate"):
        run_evaluation(recon, EvaluateConfig())


def test_json_ready_lists_non_finite_fields():
    assert json_ready({"a": math.nan, "b": 1}) == {"a": None, "b": 1, "nonfinite": ["a"], "undefined": ["a"]}
    assert json_ready({"a": math.inf}) == {"a": None, "nonfinite": ["a"]}
