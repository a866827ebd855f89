"""Metrics: non-finite predictions are errors, invalid GT is left out, any dtype gives float64 numbers.

The oracles are naive per-pixel float64 loops over the values (cast to float64) the metric received.
"""

import math

import numpy as np
import pytest
import torch

from mvsblocks.metrics import depth_errors, range_stats

DTYPES = [torch.float16, torch.bfloat16, torch.float32, torch.float64]
NAN, INF = float("nan"), float("inf")
THRESHOLDS = (1.0, 2.0, 4.0)


def _naive_errors(estimate, target, mask, thresholds=THRESHOLDS):
    """Per-pixel loop: valid = mask & finite GT > 0; a non-finite prediction has error +inf."""
    errors = []
    for e, t, m in zip(
        estimate.double().flatten().tolist(), target.double().flatten().tolist(), mask.flatten().tolist()
    ):
        if m > 0.5 and math.isfinite(t) and t > 0:
            errors.append(abs(e - t) if math.isfinite(e) else INF)
    err = np.array(errors, dtype=np.float64)
    finite = err[np.isfinite(err)]
    return {
        "mae": err.mean(),
        "rmse": math.sqrt((err**2).mean()),
        "within": tuple(float((err <= t).sum()) / len(err) for t in thresholds),
        "count": len(err),
        "nonfinite": len(err) - len(finite),
        "finite_mae": finite.mean() if len(finite) else 0.0,
        "finite_rmse": math.sqrt((finite**2).mean()) if len(finite) else 0.0,
        "median": float(np.sort(err)[(len(err) - 1) // 2]),  # torch's lower median
    }


def _maps(shape, dtype, seed=0):
    g = torch.Generator().manual_seed(seed)
    target = (600 + 50 * torch.rand(shape, generator=g, dtype=torch.float64)).to(dtype)
    estimate = (target.double() + 3 * torch.randn(shape, generator=g, dtype=torch.float64)).to(dtype)
    mask = torch.rand(shape, generator=g) > 0.3
    return estimate, target, mask


def _check(result, expected, rel):
    for name in ("mae", "rmse", "median", "finite_mae", "finite_rmse"):
        assert getattr(result, name) == pytest.approx(expected[name], rel=rel), name
    assert result.within == pytest.approx(expected["within"], abs=1e-12)
    assert (result.count, result.nonfinite) == (expected["count"], expected["nonfinite"])


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("shape", [(1, 256, 256), (2, 300, 400)])
def test_depth_errors_match_float64_reference(dtype, shape):
    estimate, target, mask = _maps(shape, dtype)
    _check(depth_errors(estimate, target, mask.float()), _naive_errors(estimate, target, mask), rel=1e-9)


@pytest.mark.parametrize("bad", [NAN, INF, -INF])
def test_nonfinite_predictions_are_errors_not_dropped(bad):
    estimate, target, mask = _maps((1, 64, 64), torch.float32)
    mask[0, :2] = True
    estimate[0, :2] = bad
    result = depth_errors(estimate, target, mask)
    expected = _naive_errors(estimate, target, mask)
    _check(result, expected, rel=1e-9)
    assert result.nonfinite == 128 and result.mae == INF and result.rmse == INF
    clean = depth_errors(estimate[:, 2:], target[:, 2:], mask[:, 2:])
    assert result.count == clean.count + 128
    assert all(w < c for w, c in zip(result.within, clean.within))  # misses lower `within`
    assert result.finite_mae == pytest.approx(clean.mae)


def test_median_counts_nonfinite_as_infinite():
    target = torch.full((5,), 10.0)
    estimate = torch.tensor([10.0, 11.0, NAN, INF, NAN])
    assert depth_errors(estimate, target, torch.ones(5)).median == INF
    estimate = torch.tensor([10.0, 11.0, 13.0, NAN, 10.5])
    assert depth_errors(estimate, target, torch.ones(5)).median == 1.0


def test_nonfinite_prediction_outside_the_mask_is_ignored():
    estimate, target, mask = _maps((1, 16, 16), torch.float32)
    mask[0, 0] = False
    estimate[0, 0] = NAN
    result = depth_errors(estimate, target, mask)
    assert result.nonfinite == 0 and math.isfinite(result.mae)


@pytest.mark.parametrize("bad", [NAN, INF, -INF, 0.0, -5.0])
def test_invalid_ground_truth_is_left_out(bad):
    estimate, target, mask = _maps((1, 32, 32), torch.float32)
    target[0, :3] = bad
    mask[0, :3] = True
    result = depth_errors(estimate, target, mask)
    reference = depth_errors(estimate[:, 3:], target[:, 3:], mask[:, 3:])
    assert result == reference


def test_empty_is_undefined_not_zero():
    result = depth_errors(torch.full((4,), NAN), torch.full((4,), NAN), torch.ones(4))
    assert result.count == 0 and math.isnan(result.mae) and all(math.isnan(w) for w in result.within)
    stats = range_stats(torch.zeros(3), torch.ones(3), torch.full((3,), -1.0), torch.ones(3))
    assert stats.count == 0 and math.isnan(stats.coverage) and math.isnan(stats.mean_length)


def test_bad_arguments():
    x = torch.ones(2, 3)
    with pytest.raises(ValueError, match=r"`estimate` \(2, 3\), `target` \(2, 3\), `mask` \(3,\)"):
        depth_errors(x, x, torch.ones(3))
    with pytest.raises(ValueError, match=r"`thresholds\[1\]` must be a number >= 0"):
        depth_errors(x, x, x, thresholds=(1.0, NAN))
    with pytest.raises(ValueError, match=r"`thresholds\[0\]` must be a number >= 0"):
        depth_errors(x, x, x, thresholds=(-1.0,))
    with pytest.raises(ValueError, match=r"`hi` \(3,\)"):
        range_stats(x, torch.ones(3), x, x)
    with pytest.raises(TypeError, match="`mask` must be a torch.Tensor"):
        range_stats(x, x, x, [1.0])


# ------------------------------------------------------------------------------------------ ranges
def _naive_ranges(lo, hi, target, mask):
    covered, lengths, nonfinite = [], [], 0
    rows = zip(*(t.double().flatten().tolist() for t in (lo, hi, target)), mask.flatten().tolist())
    for low, high, t, m in rows:
        if not (m > 0.5 and math.isfinite(t) and t > 0):
            continue
        finite = math.isfinite(low) and math.isfinite(high)
        nonfinite += not finite
        covered.append(finite and low <= t <= high)
        lengths.append(max(high - low, 0.0) if finite else INF)
    finite_lengths = [v for v in lengths if math.isfinite(v)]
    return {
        "coverage": sum(covered) / len(covered),
        "mean_length": float(np.mean(lengths)),
        "count": len(covered),
        "nonfinite": nonfinite,
        "finite_mean_length": float(np.mean(finite_lengths)) if finite_lengths else 0.0,
    }


def _ranges(shape, dtype, seed=0):
    g = torch.Generator().manual_seed(seed)
    target = (600 + 50 * torch.rand(shape, generator=g, dtype=torch.float64)).to(dtype)
    centre = target.double() + 4 * torch.randn(shape, generator=g, dtype=torch.float64)
    half = 6 * torch.rand(shape, generator=g, dtype=torch.float64)
    mask = torch.rand(shape, generator=g) > 0.3
    return (centre - half).to(dtype), (centre + half).to(dtype), target, mask


def _check_ranges(result, expected):
    assert result.coverage == pytest.approx(expected["coverage"], abs=1e-12)
    assert result.mean_length == pytest.approx(expected["mean_length"], rel=1e-9)
    assert result.finite_mean_length == pytest.approx(expected["finite_mean_length"], rel=1e-9)
    assert (result.count, result.nonfinite) == (expected["count"], expected["nonfinite"])


@pytest.mark.parametrize("dtype", DTYPES)
def test_range_stats_match_float64_reference(dtype):
    lo, hi, target, mask = _ranges((2, 256, 256), dtype)
    _check_ranges(range_stats(lo, hi, target, mask), _naive_ranges(lo, hi, target, mask))


@pytest.mark.parametrize("bad_lo, bad_hi", [(NAN, 700.0), (500.0, NAN), (-INF, INF), (-INF, 700.0), (500.0, INF)])
def test_nonfinite_bounds_never_cover(bad_lo, bad_hi):
    lo, hi, target, mask = _ranges((1, 32, 32), torch.float32)
    lo[0, :2], hi[0, :2], mask[0, :2] = bad_lo, bad_hi, True
    result = range_stats(lo, hi, target, mask)
    _check_ranges(result, _naive_ranges(lo, hi, target, mask))
    clean = range_stats(lo[:, 2:], hi[:, 2:], target[:, 2:], mask[:, 2:])
    assert result.nonfinite == 64 and result.count == clean.count + 64
    assert result.coverage < clean.coverage and result.mean_length == INF
    assert result.finite_mean_length == pytest.approx(clean.mean_length)


def test_inverted_range_is_empty():
    stats = range_stats(torch.tensor([5.0, 1.0]), torch.tensor([3.0, 2.0]), torch.tensor([4.0, 1.5]), torch.ones(2))
    assert stats.coverage == 0.5 and stats.mean_length == 0.5
