"""The depth-range rules, the range-aware confidence and the adaptive fusion rule, against closed forms."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mvsblocks.apps.range_confidence import at_range_bounds, edge_of_sweep, range_aware_confidence
from mvsblocks.apps.reconstruct.depth_range import (
    CLOSED_COVERAGE,
    GRID,
    SparseEvidence,
    probe_extent,
    probe_planes,
    sparse_evidence,
    view_range,
)
from mvsblocks.fusion import FusionConfig, FusionView, fuse_and_count, fuse_depth_maps
from mvsblocks.synthetic import Plane, horizontal_rig, render_depth


def _grid_pixels(width: int, height: int, cells: int) -> np.ndarray:
    """One pixel in each of the first ``cells`` cells of the coverage grid (row-major)."""
    centres = [((i % GRID + 0.5) * width / GRID, (i // GRID + 0.5) * height / GRID) for i in range(cells)]
    return np.array(centres)


def test_sparse_range_is_the_importers_percentile_rule():
    rng = np.random.default_rng(0)
    z = rng.uniform(50.0, 80.0, 4000)
    xy = rng.uniform(0, 1, (4000, 2)) * [320, 240]
    e = sparse_evidence(z, xy, 320, 240, "v")
    p1, p99 = np.percentile(z, (1, 99))
    assert e.lo == pytest.approx(p1 - 0.1 * (p99 - p1)) and e.hi == pytest.approx(p99 + 0.1 * (p99 - p1))
    flat = sparse_evidence(np.full(50, 40.0), xy[:50], 320, 240, "v")  # no spread: 1 % of the depth
    assert flat.lo == pytest.approx(40.0 - 0.04) and flat.hi == pytest.approx(40.0 + 0.04)
    near = sparse_evidence(np.r_[np.full(50, 1.0), np.full(50, 100.0)], xy[:100], 320, 240, "v")
    assert near.lo == pytest.approx(0.5)  # never below half the 1st percentile
    assert e.coverage == 1.0 and not e.open and e.points == 4000


def test_open_when_points_leave_cells_empty_or_trail_far():
    z = np.full(GRID * GRID, 10.0)
    full = sparse_evidence(z, _grid_pixels(64, 48, GRID * GRID), 64, 48, "v")
    assert full.coverage == 1.0 and not full.open
    cells = int(np.ceil(CLOSED_COVERAGE * GRID * GRID)) - 1  # one cell short of closed
    sparse = sparse_evidence(z[:cells], _grid_pixels(64, 48, cells), 64, 48, "v")
    assert sparse.open and sparse.coverage == cells / GRID**2
    tail = np.full(10 * GRID * GRID, 10.0)
    tail[0] = 10.0 * 1.6  # one point in 640 beyond 1.5 x the 99th percentile (10)
    assert sparse_evidence(tail, np.tile(_grid_pixels(64, 48, GRID * GRID), (10, 1)), 64, 48, "v").open


def test_sparse_range_without_points_in_front_names_the_view():
    with pytest.raises(ValueError, match="view 7.*--depth-range"):
        sparse_evidence(np.array([-1.0, np.nan]), np.zeros((2, 2)), 8, 8, "view 7")


def test_probe_planes_are_uniform_in_inverse_depth():
    planes = probe_planes(SparseEvidence(10.0, 20.0, 5, 0.5, 20.0, True), 48).double()
    inverse = 1.0 / planes
    np.testing.assert_allclose(torch.diff(inverse).numpy(), float(inverse[1] - inverse[0]), rtol=1e-4)
    assert float(planes[0]) == pytest.approx(5.0) and float(planes[-1]) == pytest.approx(500.0, rel=1e-5)


def test_probe_extent_ignores_untrusted_pixels_and_needs_enough():
    depth = torch.full((20, 20), 100.0)
    depth[:10] = 7.0
    confidence = torch.ones(20, 20)
    confidence[:10] = 0.0  # the 7.0 pixels are at a range bound: not trusted
    lo, hi = probe_extent(depth, confidence)
    assert lo == pytest.approx(75.0) and hi == pytest.approx(125.0)
    assert probe_extent(depth, torch.zeros(20, 20)) is None


def test_view_range_is_the_union():
    e = SparseEvidence(10.0, 20.0, 5, 0.5, 20.0, True)
    assert view_range(e, (5.0, 15.0))[:3] == (5.0, 20.0, "sparse+probe")


def test_range_aware_confidence_zeroes_the_ends():
    planes = torch.linspace(10.0, 50.0, 9)  # spacing 5
    depth = torch.tensor([[10.0, 14.9, 15.1, 30.0, 44.9, 45.0, 60.0]])
    expected = [False, False, True, True, True, False, False]
    assert (~at_range_bounds(depth, planes)).tolist()[0] == expected
    confidence = range_aware_confidence(torch.full_like(depth, 0.9), depth, planes)
    assert confidence.tolist()[0] == [pytest.approx(0.9) if keep else 0.0 for keep in expected]


def test_edge_of_sweep_against_a_loop():
    torch.manual_seed(0)
    probability = torch.softmax(torch.randn(6, 3, 4) * 4, dim=0)
    out = edge_of_sweep(probability, (6, 8))  # nearest-upsampled by 2
    for y in range(6):
        for x in range(8):
            p = probability[:, y // 2, x // 2]
            expected = float(sum(j * p[j] for j in range(6)))
            assert bool(out[y, x]) == (expected < 1 or expected > 4)


def _two_views(confidence: float = 1.0):
    K, E = horizontal_rig(2, 8, 12, focal=20.0, baseline=1.0)
    depth, _ = render_depth([Plane((0, 0, 50.0), (0, 0, -1.0))], K, E, 8, 12)
    return [FusionView(d, torch.full((8, 12), confidence), torch.rand(3, 8, 12), k.float(), e.float())
            for d, k, e in zip(depth, K, E)]  # fmt: skip


def test_two_views_fuse_with_the_default_and_not_with_the_official_rule():
    views = _two_views()
    assert FusionConfig().required_views(1) == 1
    default = fuse_and_count(views, [[1], [0]])
    assert default.counts.kept > 0 and default.counts.kept == default.cloud.points.shape[0]
    official = fuse_and_count(views, [[1], [0]], FusionConfig(min_views=3))
    assert official.cloud.points.shape[0] == 0
    assert official.counts.inconsistent == official.counts.pixels - official.counts.low_confidence
    assert official.counts.largest_filter() == ("inconsistent", "--min-views")


def test_filter_counts_add_up():
    views = _two_views(confidence=0.5)
    counts = fuse_and_count(views, [[1], [0]]).counts
    assert counts.pixels == 2 * 8 * 12 and counts.low_confidence == counts.pixels and counts.kept == 0
    assert counts.largest_filter()[1] == "--conf-threshold"


def test_half_precision_views_are_upcast():
    views = [v._replace(depth=v.depth.half()) for v in _two_views()]
    cloud = fuse_depth_maps(views, [[1], [0]])
    assert cloud.points.dtype == torch.float32 and cloud.points.shape[0] > 0
