"""Reprojection tolerances against the stereo formula and a naive finite-difference projection."""

import math

import pytest
import torch

from mvsblocks.metrics import reprojection_tolerance, tolerance_errors, tolerance_ms
from mvsblocks.synthetic import capture_rig, horizontal_rig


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
    assert empty.count == 0 and all(math.isnan(v) for v in (*empty.bad, empty.mae, empty.relative_mae))
    with pytest.raises(ValueError, match="`tolerance` must have the shape"):
        tolerance_errors(pred, gt, gt > 0, tol[0])
    with pytest.raises(ValueError, match="`multiples`"):
        tolerance_errors(pred, gt, gt > 0, tol, (0.0,))


def _naive_seen_tolerance(K, E, depth, v, u, height, width):
    """1 / the fastest central-difference rate over the source views the point projects inside (``inf``: none)."""
    ray = torch.linalg.inv(K[0]) @ torch.tensor([u, v, 1.0], dtype=torch.float64)
    step = 1e-6 * depth
    rates = []
    for view in range(1, K.shape[0]):
        a = _project(K[view], E[view], ray * depth)
        rate = _project(K[view], E[view], ray * (depth + step)) - _project(K[view], E[view], ray * (depth - step))
        cam = E[view][:3, :3] @ (ray * depth) + E[view][:3, 3]
        if cam[2] > 0 and -0.5 <= a[0] <= width - 0.5 and -0.5 <= a[1] <= height - 0.5:
            rates.append(float(rate.norm()) / (2 * step))
    return 1.0 / max(rates) if rates else math.inf


@pytest.mark.parametrize("kind, spread", [("line", 0.3), ("arc", 30.0), ("stereo", 0.4)])
def test_seen_only_counts_the_views_a_point_lands_in(kind, spread):
    height, width = 6, 10
    K, E = capture_rig(kind, 3, height, width, 8.0, 100.0, spread, torch.Generator().manual_seed(7))
    K, E = K.double(), E.double()
    # near points fall outside the source images, far ones inside
    depth = torch.linspace(5.0, 400.0, height * width, dtype=torch.float64).reshape(height, width)
    tolerance = reprojection_tolerance(depth, K, E, seen_only=True)
    unseen = 0
    for v in range(height):
        for u in range(width):
            expected = _naive_seen_tolerance(K, E, float(depth[v, u]), v, u, height, width)
            unseen += math.isinf(expected)
            assert float(tolerance[v, u]) == pytest.approx(expected, rel=1e-5)
    assert 0 < unseen < height * width  # the case has both kinds of points
    every_view = reprojection_tolerance(depth, K, E)
    assert bool((tolerance >= every_view).all())


def test_tolerance_ms_is_the_per_sample_tolerance_at_each_stage():
    from mvsblocks.geometry import Cameras, cameras_to_casmvsnet

    samples = [capture_rig("arc", 3, 16, 24, 20.0, 200.0, 20.0, torch.Generator().manual_seed(s)) for s in (1, 2)]
    K, E = torch.stack([k for k, _ in samples]), torch.stack([e for _, e in samples])
    scales = {"stage1": 0.25, "stage2": 0.5, "stage3": 1.0}
    proj = cameras_to_casmvsnet(Cameras(K, E), stage_scales=tuple(scales.values()), mode="stride")
    gen = torch.Generator().manual_seed(3)
    depth_ms = {k: 150.0 + 100.0 * torch.rand(2, int(16 * s), int(24 * s), generator=gen) for k, s in scales.items()}
    depth_ms["stage3"][0, 0, 0] = 0.0  # no ground truth
    got = tolerance_ms(depth_ms, proj)
    for stage, s in scales.items():
        assert got[stage].dtype == torch.float32 and got[stage].shape == depth_ms[stage].shape
        for b in range(2):
            K_stage = K[b].clone()
            K_stage[:, :2] *= s  # stride mode: the first two rows times the scale
            expected = reprojection_tolerance(depth_ms[stage][b], K_stage, E[b], seen_only=True)
            torch.testing.assert_close(got[stage][b].double(), expected, rtol=1e-5, atol=0)
    assert math.isinf(float(got["stage3"][0, 0, 0]))
    with pytest.raises(KeyError, match="`proj_ms` has no entry 'stage3'"):
        tolerance_ms(depth_ms, {k: proj[k] for k in ("stage1", "stage2")})
    with pytest.raises(ValueError, match="proj_ms\\['stage1'\\]"):
        tolerance_ms({"stage1": depth_ms["stage1"]}, {"stage1": proj["stage1"][:1]})
