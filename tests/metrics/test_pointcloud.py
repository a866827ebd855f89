"""DTU accuracy / completeness and the F-score: hand-computed oracles, the DTU files, edge cases."""

import math

import numpy as np
import pytest
import scipy.io
import torch

from mvsblocks.io import DataFormatError
from mvsblocks.metrics import (
    ObservationMask,
    downsample_points,
    dtu_metrics,
    fscore,
    load_dtu_observation_mask,
    load_dtu_plane,
    points_above_plane,
    points_in_observation_mask,
)

BACKENDS = ["kdtree", "torch"]


def _plane_grid(n=11, spacing=0.5):
    """An n x n grid in z = 0 with the given spacing (float64)."""
    axis = torch.arange(n, dtype=torch.float64) * spacing
    x, y = torch.meshgrid(axis, axis, indexing="ij")
    return torch.stack([x.reshape(-1), y.reshape(-1), torch.zeros(n * n, dtype=torch.float64)], dim=1)


def _line(start, stop):
    """Points (x, 0, 0) for x = start .. stop - 1."""
    x = torch.arange(start, stop, dtype=torch.float64)
    return torch.stack([x, torch.zeros_like(x), torch.zeros_like(x)], dim=1)


def _naive_greedy(points, density):
    kept = []
    for p in points.tolist():
        if all(math.dist(p, q) >= density for q in kept):
            kept.append(p)
    return kept


# --- downsampling --------------------------------------------------------------------------------------


def test_downsample_is_the_greedy_rule_and_has_the_spacing_property():
    points = torch.rand(400, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    density = 0.15
    kept = downsample_points(points, density)
    assert kept.tolist() == _naive_greedy(points, density)
    pairwise = torch.cdist(kept, kept) + torch.eye(len(kept), dtype=torch.float64) * 10
    assert pairwise.min() >= density  # the spacing property
    assert torch.cdist(points, kept).min(dim=1).values.max() < density  # every dropped point is covered


def test_downsample_keeps_points_exactly_density_apart_and_drops_non_finite():
    points = torch.tensor([[0.0, 0, 0], [0.25, 0, 0], [0.5, 0, 0], [0.6, 0, 0], [math.nan, 0, 0]])
    assert downsample_points(points, 0.25).tolist() == [[0.0, 0, 0], [0.25, 0, 0], [0.5, 0, 0]]
    assert downsample_points(points, 0.0).shape == (4, 3)
    assert downsample_points(points, 0.25).dtype == torch.float32
    assert downsample_points(torch.zeros(0, 3), 0.2).shape == (0, 3)
    with pytest.raises(ValueError, match="`density` must be a finite number >= 0"):
        downsample_points(points, -1.0)


# --- DTU -----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_cloud_shifted_by_d_has_accuracy_and_completeness_d(backend):
    gt = _plane_grid()
    d = 0.3  # smaller than the grid spacing: the nearest GT point is straight below
    result = dtu_metrics(gt + torch.tensor([0.0, 0.0, d], dtype=torch.float64), gt, backend=backend)
    assert result.accuracy == pytest.approx(d, abs=1e-12) and result.completeness == pytest.approx(d, abs=1e-12)
    assert result.overall == pytest.approx(d, abs=1e-12)
    assert (result.num_pred, result.num_gt, result.pred_inliers, result.gt_inliers) == (121, 121, 121, 121)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_cloud_against_itself(backend):
    gt = _plane_grid()
    result = dtu_metrics(gt, gt, backend=backend)
    assert result[:3] == (0.0, 0.0, 0.0)
    assert fscore(gt, gt, 0.1, backend=backend)[:3] == (1.0, 1.0, 1.0)


def test_a_missing_half():
    gt, pred = _line(0, 10), _line(0, 5)
    result = dtu_metrics(pred, gt, density=0.0)
    assert result.accuracy == 0.0
    assert result.completeness == pytest.approx((1 + 2 + 3 + 4 + 5) / 10)  # x = 5..9 are 1..5 from x = 4
    score = fscore(pred, gt, 0.5)
    assert score.precision == 1.0 and score.recall == 0.5 and score.fscore == pytest.approx(2 / 3)


def test_the_outlier_cap_leaves_far_points_out_of_the_means():
    gt = _line(0, 10)
    pred = torch.cat([_line(0, 10) + torch.tensor([0, 0, 1.0], dtype=torch.float64), torch.tensor([[0, 0, 25.0]])])
    result = dtu_metrics(pred, gt, density=0.0, max_distance=20.0)
    assert result.accuracy == 1.0 and result.pred_inliers == 10 and result.num_pred == 11
    uncapped = dtu_metrics(pred, gt, density=0.0, max_distance=30.0)
    assert uncapped.accuracy == pytest.approx((10 * 1.0 + 25.0) / 11)
    at_cap = dtu_metrics(pred, gt, density=0.0, max_distance=25.0)  # a distance equal to the cap counts
    assert at_cap.pred_inliers == 11


def test_density_thins_the_prediction_before_both_means():
    gt = _line(0, 3)
    pred = torch.tensor([[0.0, 0, 0], [0.1, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    result = dtu_metrics(pred, gt, density=0.2)  # the point at 0.1 is thinned away (it would add 0.1 / 4)
    assert result.num_pred == 3 and result.accuracy == 0.0


def _write_obs_mask(path):
    """Voxels of side 1 centred at x = 0..3, y = z = 0; observed: x = 0 and 1."""
    mask = np.zeros((4, 1, 1), dtype=bool)
    mask[:2] = True
    scipy.io.savemat(path, {"BB": np.array([[0.0, 0, 0], [3, 0, 0]]), "Res": np.array([[1.0]]), "ObsMask": mask})


def test_the_observation_mask_restricts_the_accuracy(tmp_path):
    _write_obs_mask(tmp_path / "ObsMask1_10.mat")
    volume = load_dtu_observation_mask(tmp_path / "ObsMask1_10.mat")
    assert volume.mask.shape == (4, 1, 1) and volume.resolution == 1.0 and volume.bounds.shape == (2, 3)
    gt = _line(0, 4)
    pred = torch.tensor([[0.0, 0, 0.2], [1.0, 0, 0.4], [3.0, 0, 0.45], [9.0, 0, 0]])  # the last two unobserved
    assert points_in_observation_mask(pred, volume).tolist() == [True, True, False, False]
    result = dtu_metrics(pred, gt, density=0.0, observation_mask=volume)
    assert result.num_pred == 2 and result.accuracy == pytest.approx(0.3)
    assert result.completeness == pytest.approx((0.2 + 0.4 + math.sqrt(1 + 0.4**2) + 0.45) / 4)  # all predictions


def test_the_ground_plane_restricts_the_completeness(tmp_path):
    scipy.io.savemat(tmp_path / "Plane1.mat", {"P": np.array([[0.0], [0.0], [1.0], [-1.0]])})  # z > 1
    plane = load_dtu_plane(tmp_path / "Plane1.mat")
    assert plane.tolist() == [0.0, 0.0, 1.0, -1.0]
    gt = torch.tensor([[0.0, 0, 2], [0.0, 0, 3], [5.0, 0, 0], [6.0, 0, 0]])  # the last two below the plane
    assert points_above_plane(gt, plane).tolist() == [True, True, False, False]
    pred = torch.tensor([[0.0, 0, 2], [0.0, 0, 3]])
    assert dtu_metrics(pred, gt, density=0.0, ground_plane=plane)[:3] == (0.0, 0.0, 0.0)
    assert dtu_metrics(pred, gt, density=0.0).completeness > 0


def test_non_finite_points_are_errors_and_empty_clouds_undefined():
    gt = _line(0, 3)
    with_nan = torch.tensor([[0.0, 0, 0], [math.nan, 0, 0]])
    result = dtu_metrics(with_nan, gt, density=0.0)
    assert result.nonfinite == 1 and result.num_pred == 2 and result.pred_inliers == 1 and result.accuracy == 0.0
    empty = dtu_metrics(torch.zeros(0, 3), gt)
    assert (empty.completeness, empty.num_pred, empty.gt_inliers) == (math.inf, 0, 0)
    assert math.isnan(empty.accuracy) and math.isnan(empty.overall)  # no prediction: no accuracy
    both = dtu_metrics(torch.zeros(0, 3), torch.zeros(0, 3))
    assert all(math.isnan(v) for v in both[:3])


# --- F-score -------------------------------------------------------------------------------------------


def test_fscore_edge_cases():
    gt = _line(0, 4)
    no_pred, no_gt = fscore(torch.zeros(0, 3), gt, 1.0), fscore(gt, torch.zeros(0, 3), 1.0)
    assert math.isnan(no_pred.precision) and no_pred[1:3] == (0.0, 0.0)  # recall 0: F is 0 whatever P is
    assert math.isnan(no_gt.recall) and (no_gt.precision, no_gt.fscore) == (0.0, 0.0)
    assert all(math.isnan(v) for v in fscore(torch.zeros(0, 3), torch.zeros(0, 3), 1.0)[:3])
    far = fscore(gt + 100, gt, 1.0)
    assert far[:3] == (0.0, 0.0, 0.0) and far.num_pred == 4 and far.num_gt == 4
    half = fscore(torch.tensor([[0.0, 0, 0], [math.nan, 0, 0]]), gt[:1], 0.5)  # a NaN point is a miss
    assert (half.precision, half.recall) == (0.5, 1.0)
    assert fscore(gt + torch.tensor([0, 0, 1.0], dtype=torch.float64), gt, 1.0).precision == 0.0  # strict < tau


@pytest.mark.parametrize("tau", [0.0, -1.0, math.nan, math.inf])
def test_fscore_rejects_a_bad_tau(tau):
    with pytest.raises(ValueError, match="`tau` must be a finite number > 0"):
        fscore(_line(0, 2), _line(0, 2), tau)


def test_bad_shapes_name_the_argument():
    with pytest.raises(ValueError, match=r"`pred` must have shape \(N, 3\), got \(2, 4\)"):
        dtu_metrics(torch.zeros(2, 4), _line(0, 2))
    with pytest.raises(ValueError, match=r"`gt` must have shape \(N, 3\), got \(3,\)"):
        fscore(_line(0, 2), torch.zeros(3), 1.0)
    with pytest.raises(ValueError, match="`max_distance` must be a finite number > 0"):
        dtu_metrics(_line(0, 2), _line(0, 2), max_distance=0)
    with pytest.raises(ValueError, match="`ground_plane` must be 4 numbers"):
        dtu_metrics(_line(0, 2), _line(0, 2), ground_plane=[0, 0, 1])
    with pytest.raises(ValueError, match="`observation_mask.mask` must be 3-D"):
        dtu_metrics(_line(0, 2), _line(0, 2), observation_mask=ObservationMask(np.ones((2, 2)), np.zeros((2, 3)), 1.0))


def test_malformed_dtu_files(tmp_path):
    scipy.io.savemat(tmp_path / "bad.mat", {"BB": np.zeros((2, 3)), "Res": 1.0})
    with pytest.raises(DataFormatError, match="expected a variable 'ObsMask'"):
        load_dtu_observation_mask(tmp_path / "bad.mat")
    scipy.io.savemat(tmp_path / "plane.mat", {"P": np.zeros(3)})
    with pytest.raises(DataFormatError, match="`P` must be 4 finite numbers"):
        load_dtu_plane(tmp_path / "plane.mat")
    (tmp_path / "junk.mat").write_bytes(b"not a mat file at all")
    with pytest.raises(DataFormatError, match="not a readable .mat file"):
        load_dtu_plane(tmp_path / "junk.mat")
    with pytest.raises(FileNotFoundError):
        load_dtu_plane(tmp_path / "missing.mat")
