"""The applications' one depth-estimator interface, against the functions it wraps and an analytic plane."""

from __future__ import annotations

import pytest
import torch

from mvsblocks.apps.estimators import (
    SWEEPS,
    NetworkEstimator,
    ReferenceSweepEstimator,
    SweepEstimator,
    network_estimator,
    sweep_estimator,
)
from mvsblocks.apps.range_confidence import range_aware_confidence
from mvsblocks.apps.reconstruct import ReconstructConfig
from mvsblocks.apps.reconstruct.estimators import depth_estimator, estimate_view
from mvsblocks.apps.reconstruct.views import ViewBatch
from mvsblocks.baselines import classical_plane_sweep, plane_sweep
from mvsblocks.geometry import Cameras, cameras_to_casmvsnet, projection_matrices
from mvsblocks.models import DDRNet, DDRNetConfig
from mvsblocks.synthetic import horizontal_rig, render_plane_views

H, W, DEPTH = 32, 64, 20.0


@pytest.fixture(scope="module")
def plane():
    """Three parallel cameras facing a fronto-parallel textured plane at z = 20 (exact depth everywhere)."""
    K, E = horizontal_rig(3, H, W, focal=40.0, baseline=2.0)
    views = render_plane_views(K, E, H, W, torch.tensor([0, 0, DEPTH]), torch.tensor([0, 0, 1.0]))
    planes = (10.0 + 0.5 * torch.arange(40.0))[None]
    return views.images[None], Cameras(K[None].float(), E[None].float()), planes


def test_the_sweep_finds_the_plane_and_its_confidence_knows_the_range(plane):
    images, cameras, planes = plane
    out = sweep_estimator("census-guided")(images, cameras, planes)
    assert out.depth.shape == out.confidence.shape == (1, H, W) and out.outputs is None
    seen = (out.depth - DEPTH).abs()[..., 4:]  # no source sees the 4 leftmost columns at z = 20
    assert (seen < 0.5).float().mean() > 0.98
    assert float(out.confidence.min()) >= 0.0 and float(out.confidence.max()) <= 1.0
    # the plane's depth 20 lies inside the sweep 10 .. 29.5: range-aware, the confidence stays high there
    assert float(out.confidence[..., 4:].median()) > 0.5
    # with the sweep's planes all in front of the plane, most depths pile up at the far end: confidence 0 there
    short = (5.0 + 0.25 * torch.arange(40.0))[None]
    near = sweep_estimator("census-guided")(images, cameras, short)
    at_end = near.depth >= short[0, -2]
    assert at_end.float().mean() > 0.5 and float(near.confidence[at_end].max()) == 0.0


def test_the_sweeps_equal_the_functions_they_wrap(plane):
    images, cameras, planes = plane
    proj = projection_matrices(cameras.intrinsics, cameras.extrinsics).float()
    reference = ReferenceSweepEstimator()(images, cameras, planes)
    assert reference.confidence is None
    assert torch.equal(reference.depth, plane_sweep(images, proj, planes, window=5))
    guided = SweepEstimator("zncc", cost="zncc", aggregation="box", radius=2)(images, cameras, planes)
    direct = classical_plane_sweep(images, proj, planes, cost="zncc", aggregation="box", radius=2)
    assert torch.equal(guided.depth, direct.depth)
    expected = range_aware_confidence(direct.confidence[0], direct.depth[0], planes[0])
    assert torch.equal(guided.confidence[0], expected)


def test_a_casmvsnet_layout_gives_what_the_cameras_give(plane):
    images, cameras, planes = plane
    estimator = sweep_estimator("census-guided")
    from_layout = estimator(images, cameras_to_casmvsnet(cameras), planes)
    from_cameras = estimator(images, cameras, planes)
    assert torch.allclose(from_layout.depth, from_cameras.depth, atol=1e-4)


def test_the_network_estimator_is_the_network(plane):
    images, cameras, planes = plane
    torch.manual_seed(0)
    model = DDRNet(DDRNetConfig(num_hypotheses=(16, 8, 8))).eval()
    images2 = torch.cat([images, images.flip(-1)])  # a batch of two items
    cameras2 = Cameras(cameras.intrinsics.expand(2, -1, -1, -1), cameras.extrinsics.expand(2, -1, -1, -1))
    planes2 = planes.expand(2, -1)
    out = NetworkEstimator(model)(images2, cameras2, planes2)
    with torch.inference_mode():
        direct = model(images2, cameras2, planes2)
    assert torch.equal(out.depth, direct.depth.float())
    assert out.outputs is not None and len(out.outputs.stages) == 3
    first = direct.stages[0]
    for b in range(2):
        expected = range_aware_confidence(
            direct.confidence[b], direct.depth[b], first.hypotheses[b, :, 0, 0], first.probability[b]
        )
        assert torch.equal(out.confidence[b], expected)


def test_reconstruct_asks_the_same_interface(plane):
    images, cameras, planes = plane
    batch = ViewBatch(images, cameras, planes, None, None)
    config = ReconstructConfig(method="plane-sweep", sweep_aggregation="box", sweep_radius=2)
    estimator = depth_estimator(config, torch.device("cpu"))
    depth, confidence = estimate_view(estimator, batch)
    out = SweepEstimator("x", aggregation="box", radius=2)(images, cameras, planes)
    assert torch.equal(depth, out.depth[0]) and torch.equal(confidence, out.confidence[0])
    with pytest.raises(ValueError, match="gives no confidence"):
        estimate_view(ReferenceSweepEstimator(), batch)


def test_bad_arguments_are_refused_by_name():
    with pytest.raises(ValueError, match=r"unknown plane sweep 'nope'.*census-guided"):
        sweep_estimator("nope")
    with pytest.raises(TypeError, match=r"unknown option\(s\) \['windw'\]"):
        SweepEstimator(windw=5)
    with pytest.raises(ValueError, match="`window` must be odd"):
        SweepEstimator(window=4)
    with pytest.raises(TypeError, match="`model` must be a DDRNet"):
        NetworkEstimator(torch.nn.Linear(2, 2))
    with pytest.raises(FileNotFoundError, match="shipped weights are .*synthetic-v1"):
        network_estimator("no-such-weights.pt", torch.device("cpu"))


def test_shipped_names_load_by_name():
    estimator = network_estimator("synthetic-v1", torch.device("cpu"))
    assert estimator.name == "DDRNet synthetic-v1" and estimator.size_multiple == 32
    assert sorted(SWEEPS) == ["census-guided", "plane-sweep", "zncc-guided"]
