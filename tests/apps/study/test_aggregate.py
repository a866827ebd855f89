"""The study's statistics against naive loops and hand-computed values."""

import math
import statistics

import pytest
import torch

from mvsblocks.apps.study import aggregate_runs, coverage_curve, difference, length_histogram, mean_spread
from mvsblocks.apps.study.aggregate import CURVE_FACTORS, LENGTH_BINS, coverage_at_length


def test_mean_spread_matches_statistics_module():
    values = [0.8391, 0.8435, 0.8441, 0.7310]
    stat = mean_spread(values)
    assert stat["mean"] == pytest.approx(statistics.fmean(values))
    assert stat["std"] == pytest.approx(statistics.stdev(values))
    assert (stat["min"], stat["max"], stat["n"]) == (0.7310, 0.8441, 4)


def test_mean_spread_skips_missing_values_and_handles_none_at_all():
    assert mean_spread([None, 2.0, None, 4.0]) == {"mean": 3.0, "std": math.sqrt(2.0), "min": 2.0, "max": 4.0, "n": 2}
    assert mean_spread([5.0])["std"] == 0.0
    assert mean_spread([None, None]) == {"mean": None, "std": None, "min": None, "max": None, "n": 0}
    assert mean_spread([])["n"] == 0


def test_length_histogram_matches_a_naive_loop():
    gen = torch.Generator().manual_seed(3)
    lengths = torch.exp(torch.randn(500, generator=gen) * 2.5)  # spans below and above the edges
    shares = length_histogram(lengths)
    naive = [0] * (len(LENGTH_BINS) - 1)
    for value in lengths.tolist():
        index = sum(1 for edge in LENGTH_BINS[1:-1] if value >= edge)  # bin i holds [edge_i, edge_i+1)
        naive[index] += 1
    assert shares == pytest.approx([n / 500 for n in naive])
    assert sum(shares) == pytest.approx(1.0)
    assert length_histogram(torch.zeros(0)) == [0.0] * (len(LENGTH_BINS) - 1)


def test_coverage_curve_matches_per_pixel_loop():
    gen = torch.Generator().manual_seed(0)
    centre, half = torch.randn(300, generator=gen), torch.rand(300, generator=gen) + 0.1
    gt = centre + torch.randn(300, generator=gen)
    curve = coverage_curve(centre - half, centre + half, gt)
    assert curve["factor"] == list(CURVE_FACTORS) and 1.0 in curve["factor"]
    for factor, length, coverage in zip(curve["factor"], curve["length"], curve["coverage"]):
        inside = [abs(g - c) <= factor * h for g, c, h in zip(gt.tolist(), centre.tolist(), half.tolist())]
        assert coverage == pytest.approx(sum(inside) / 300)
        assert length == pytest.approx(2 * factor * half.double().mean().item())
    assert curve["coverage"] == sorted(curve["coverage"])  # a wider range covers at least as much


def test_coverage_curve_at_factor_one_is_the_plain_coverage():
    lo, hi = torch.tensor([0.0, 0.0, 2.0]), torch.tensor([1.0, 4.0, 3.0])
    gt = torch.tensor([0.5, 5.0, 2.0])  # inside, outside, on the edge
    curve = coverage_curve(lo, hi, gt, (1.0,))
    assert curve["coverage"] == [pytest.approx(2 / 3)] and curve["length"] == [pytest.approx(2.0)]
    assert coverage_curve(torch.zeros(0), torch.zeros(0), torch.zeros(0), (1.0, 2.0))["coverage"] == [0.0, 0.0]


def test_aggregate_runs_by_kind():
    runs = [
        {"mae": 1.0, "accuracy": None, "hist": [1.0, 0.0], "curve": {"length": [1.0, 2.0], "coverage": [0.2, 0.4]}},
        {"mae": 3.0, "accuracy": 4.0, "hist": [0.5, 0.5], "curve": {"length": [3.0, 4.0], "coverage": [0.4, 0.8]}},
    ]
    out = aggregate_runs(runs)
    assert out["mae"]["mean"] == 2.0 and out["mae"]["std"] == pytest.approx(math.sqrt(2))
    assert out["accuracy"]["n"] == 1 and out["accuracy"]["mean"] == 4.0
    assert out["hist"] == [0.75, 0.25]
    assert out["curve"] == {"length": [2.0, 3.0], "coverage": [pytest.approx(0.3), pytest.approx(0.6)]}
    with pytest.raises(ValueError, match="at least one run"):
        aggregate_runs([])
    with pytest.raises(ValueError, match="same metrics"):
        aggregate_runs([{"mae": 1.0}, {"rmse": 1.0}])


def test_difference_uses_welch_standard_error():
    a, b = mean_spread([1.0, 2.0, 3.0]), mean_spread([4.0, 6.0])
    result = difference(a, b)
    assert result["delta"] == pytest.approx(2.0 - 5.0)
    assert result["se"] == pytest.approx(math.sqrt(1.0 / 3 + 2.0 / 2))
    assert result["exceeds"] is True  # 3 > 2 × 1.155
    close = difference(mean_spread([1.0, 2.0, 3.0]), mean_spread([1.5, 2.5, 3.5]))
    assert close["exceeds"] is False
    assert difference(mean_spread([None]), a) == {"delta": None, "se": None, "exceeds": False}


def test_coverage_at_length_interpolates_in_log_length():
    curve = {"length": [1.0, 10.0, 100.0], "coverage": [0.1, 0.5, 0.9]}
    assert coverage_at_length(curve, 10.0) == pytest.approx(0.5)
    assert coverage_at_length(curve, math.sqrt(10.0)) == pytest.approx(0.3)  # halfway in log(length)
    assert coverage_at_length(curve, 0.5) == 0.1 and coverage_at_length(curve, 1e4) == 0.9
    with pytest.raises(ValueError, match="`length`"):
        coverage_at_length(curve, 0.0)
    # on a real curve, factor 1 reads back the plain coverage
    lo, hi, gt = torch.zeros(50), torch.ones(50) * 2, torch.linspace(-1.0, 3.0, 50)
    real = coverage_curve(lo, hi, gt)
    assert coverage_at_length(real, 2.0) == pytest.approx(real["coverage"][real["factor"].index(1.0)])
