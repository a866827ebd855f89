"""downsample_points: the greedy thinning of a naive loop, in memory that grows with the input.

Oracle: a Python loop of the greedy rule (keep a point unless an earlier kept point is closer than
``density``), on random inputs with duplicates and exact ties (coordinates on a 0.25 grid, so squared
distances are exact and a pair exactly ``density`` apart is "far enough").
"""

import tracemalloc

import numpy as np
import pytest
import torch

from mvsblocks.metrics import downsample_points


def _reference(points: np.ndarray, density: float) -> np.ndarray:
    """Indices kept by the greedy rule, by a plain loop over the points in order."""
    kept: list[int] = []
    for i, p in enumerate(points):
        if not np.isfinite(p).all():
            continue
        if all(float(np.sum((points[j] - p) ** 2)) >= density * density for j in kept):
            kept.append(i)
    return np.array(kept, dtype=np.int64)


def _cases():
    rng = np.random.default_rng(7)
    for trial in range(12):
        n = int(rng.integers(1, 400))
        if trial % 3 == 0:  # exact ties and duplicates: a coarse grid of multiples of 0.25
            points = rng.integers(0, 6, size=(n, 3)) * 0.25
            density = float(rng.choice([0.25, 0.5, 0.75]))
        else:
            points = rng.random((n, 3)) * float(rng.choice([0.3, 1.0, 5.0]))
            points[rng.random(n) < 0.2] = points[0]  # duplicates of the first point
            density = float(rng.choice([0.05, 0.2, 0.5]))
        points[rng.random(n) < 0.05] = np.nan
        yield points, density


@pytest.mark.parametrize("case", list(range(12)))
def test_matches_the_naive_greedy_loop(case):
    points, density = list(_cases())[case]
    expected = points[_reference(points, density)]
    kept = downsample_points(torch.from_numpy(points), density).numpy()
    np.testing.assert_array_equal(kept, expected)


@pytest.mark.parametrize("min_group", [1, 10**9])  # groups by the cell bound / neighbours counted first
def test_any_budget_gives_the_same_result(monkeypatch, min_group):
    """The block, pair and group budgets only bound memory: any split gives the greedy result."""
    import mvsblocks.metrics.pointcloud as pointcloud

    points = np.random.default_rng(3).random((600, 3)) * 0.5
    points[::7] = points[3]
    expected = points[_reference(points, 0.1)]
    monkeypatch.setattr(pointcloud, "_MIN_GROUP", min_group, raising=False)
    for block, pairs in ((5, 7), (64, 1000), (65536, 2**18)):
        monkeypatch.setattr(pointcloud, "_BLOCK", block)
        monkeypatch.setattr(pointcloud, "_PAIRS", pairs, raising=False)
        np.testing.assert_array_equal(downsample_points(points, 0.1).numpy(), expected)


def _peak_bytes(points: np.ndarray, density: float) -> int:
    tracemalloc.start()
    try:
        downsample_points(points, density)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("pairs", [None, 4096])  # the default pair budget, and a small one
def test_a_dense_cluster_needs_memory_linear_in_its_size(monkeypatch, pairs):
    """1,500 points in a 1e-3 cube at density 0.2: every pair is a neighbour (2.25 M pairs, ~75 MiB as lists)."""
    import mvsblocks.metrics.pointcloud as pointcloud

    if pairs is not None:
        monkeypatch.setattr(pointcloud, "_PAIRS", pairs, raising=False)
    n = 1500
    points = np.random.default_rng(0).random((n, 3)) * 1e-3
    kept = downsample_points(points, 0.2)
    assert kept.shape == (1, 3) and torch.equal(kept[0], torch.from_numpy(points[0]))
    peak = _peak_bytes(points, 0.2)
    assert peak < 500_000 + 400 * n, f"peak {peak / 2**20:.2f} MiB for {n} points"


def test_cells_too_small_to_index_fall_back_to_counting():
    points = torch.tensor([[0.0, 0, 0], [1.0, 0, 0], [0.0, 0, 0]], dtype=torch.float64)
    assert downsample_points(points, 1e-300).tolist() == [[0.0, 0, 0], [1.0, 0, 0]]
