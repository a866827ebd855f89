"""Reprojection tolerances against the stereo formula and a naive finite-difference projection."""

import math

import pytest
import torch

from mvsblocks.data.synthetic import capture_rig, horizontal_rig
from mvsblocks.metrics import reprojection_tolerance, tolerance_errors


def test_rectified_stereo_gives_one_pixel_of_disparity():
    K, E = horizontal_rig(3, 5, 7, focal=80.0, baseline=20.0)
    depth = torch.linspace(300.0, 900.0, 35).reshape(5, 7)
    tolerance = reprojection_tolerance(depth, K, E, pixels=2.0)
    # the widest baseline (2 b) moves fastest: 2 px of disparity is 2 z^2 / (f 2b)
    expected = 2.0 * depth.double() ** 2 / (80.0 * 40.0)
    torch.testing.assert_close(tolerance, expected, rtol=1e-9, atol=0)


def _project(K, E, point):
    cam = E[:3, :3] @ point + E[:3, 3]
    pixel = K @ cam
    return pixel[:2] / pixel[2]


@pytest.mark.parametrize("kind, spread", [("arc", 15.0), ("orbit", 20.0), ("line", 0.2), ("forward", 0.2)])
def test_matches_a_naive_finite_difference(kind, spread):
    K, E = capture_rig(kind, 3, 6, 8, 40.0, 1000.0, spread, torch.Generator().manual_seed(3))
    depth = torch.full((6, 8), 900.0, dtype=torch.float64) + torch.arange(48, dtype=torch.float64).reshape(6, 8)
    tolerance = reprojection_tolerance(depth, K, E)
    step = 1e-3
    for v, u in [(0, 0), (2, 5), (5, 7)]:
        ray = torch.linalg.inv(K[0]) @ torch.tensor([u, v, 1.0], dtype=torch.float64)
        rates = []
        for view in (1, 2):
            a = _project(K[view], E[view], ray * float(depth[v, u]))
            b = _project(K[view], E[view], ray * (float(depth[v, u]) + step))
            rates.append(float((b - a).norm()) / step)
        assert float(tolerance[v, u]) == pytest.approx(1.0 / max(rates), rel=1e-5)


def test_a_point_on_the_baseline_never_moves():
    K, E = horizontal_rig(2, 3, 3, focal=10.0, baseline=1.0)
    assert math.isinf(float(reprojection_tolerance(torch.zeros(3, 3), K, E)[1, 1]))
    with pytest.raises(ValueError, match="V >= 2"):
        reprojection_tolerance(torch.ones(3, 3), K[:1], E[:1])


def test_tolerance_errors_by_hand_and_empty_masks():
    gt = torch.tensor([[100.0, 200.0], [400.0, 0.0]])  # the 0 is no ground truth
    pred = torch.tensor([[101.0, 190.0], [400.0, 5.0]])
    tol = torch.tensor([[2.0, 4.0], [1.0, 1.0]])
    e = tolerance_errors(pred, gt, torch.ones(2, 2, dtype=torch.bool), tol, (1.0, 3.0))
    assert e.count == 3 and e.bad == pytest.approx((1 / 3, 0.0))
    assert e.mae == pytest.approx(11 / 3) and e.relative_mae == pytest.approx((0.01 + 0.05) / 3)
    empty = tolerance_errors(pred, gt, torch.zeros(2, 2, dtype=torch.bool), tol)
    assert empty.count == 0 and empty.bad == (0.0, 0.0) and empty.mae == 0.0
    with pytest.raises(ValueError, match="`tolerance` must have the shape"):
        tolerance_errors(pred, gt, gt > 0, tol[0])
    with pytest.raises(ValueError, match="`multiples`"):
        tolerance_errors(pred, gt, gt > 0, tol, (0.0,))
