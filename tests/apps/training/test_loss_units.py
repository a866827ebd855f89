"""``--loss-units``: the training loss in depth units or in pixels of reprojection, against the stereo formula."""

from __future__ import annotations

import argparse

import pytest
import torch

from mvsblocks.apps.training import train
from mvsblocks.apps.training.config import TrainConfig
from mvsblocks.apps.training.options import add_train_arguments, config_from_args
from mvsblocks.apps.training.validation import batch_loss
from mvsblocks.geometry import Cameras, cameras_to_casmvsnet
from mvsblocks.losses import MultiStageDepthLoss
from mvsblocks.synthetic import horizontal_rig
from tests._train_toy import TOY_CONFIG

pytestmark = pytest.mark.usefixtures("one_thread")

SCALES = {"stage1": 0.25, "stage2": 0.5, "stage3": 1.0}


def _smooth_l1(x: float) -> float:
    return 0.5 * x * x if abs(x) < 1.0 else abs(x) - 0.5


def _stereo_batch(z: float, delta: float, focal: float = 40.0, baseline: float = 4.0):
    """A rectified pair looking at a fronto-parallel plane at depth ``z``, and outputs off by ``delta``."""
    K, E = horizontal_rig(2, 32, 64, focal=focal, baseline=baseline)
    proj = cameras_to_casmvsnet(Cameras(K[None], E[None]), stage_scales=tuple(SCALES.values()), mode="stride")
    depth = {k: torch.full((1, int(32 * s), int(64 * s)), z) for k, s in SCALES.items()}
    batch = {"depth": depth, "mask": {k: torch.ones_like(v) for k, v in depth.items()}, "proj_matrices": proj}
    outputs = {k: {"depth": v + delta} for k, v in depth.items()}
    return batch, outputs


@pytest.mark.parametrize(("z", "delta"), [(100.0, 100.0), (100.0, -30.0), (250.0, 400.0)])
def test_pixel_units_are_the_disparity_error_of_rectified_stereo(z, delta):
    batch, outputs = _stereo_batch(z, delta)
    loss_fn = MultiStageDepthLoss(dlossw=(0.5, 1.0, 2.0), refined_weights=())
    got = batch_loss(loss_fn, outputs, batch, "pixels")
    # an error of delta moves the match by delta f_k b / z^2 pixels at stage k (f_k = 40 s_k, b = 4)
    expected = sum(a * _smooth_l1(delta * 40.0 * s * 4.0 / z**2) for a, s in zip((0.5, 1.0, 2.0), SCALES.values()))
    assert float(got) == pytest.approx(expected, rel=1e-5)
    depth_units = sum(a * _smooth_l1(delta) for a in (0.5, 1.0, 2.0))
    assert float(batch_loss(loss_fn, outputs, batch, "depth")) == pytest.approx(depth_units, rel=1e-6)


@pytest.mark.parametrize(("z", "delta"), [(100.0, 0.5), (100.0, -30.0), (2000.0, 10.0)])
def test_percent_units_are_the_error_over_one_percent_of_the_depth(z, delta):
    batch, outputs = _stereo_batch(z, delta)
    loss_fn = MultiStageDepthLoss(dlossw=(0.5, 1.0, 2.0), refined_weights=())
    expected = sum(a * _smooth_l1(100.0 * delta / z) for a in (0.5, 1.0, 2.0))
    assert float(batch_loss(loss_fn, outputs, batch, "percent")) == pytest.approx(expected, rel=1e-5)


def test_pixel_units_are_free_of_the_scene_scale():
    loss_fn = MultiStageDepthLoss(dlossw=(0.5, 1.0, 2.0), refined_weights=())
    batch, outputs = _stereo_batch(100.0, 50.0)
    small = batch_loss(loss_fn, outputs, batch, "pixels")
    batch, outputs = _stereo_batch(1000.0, 500.0, baseline=40.0)  # every length times 10
    large = batch_loss(loss_fn, outputs, batch, "pixels")
    assert float(large) == pytest.approx(float(small), rel=1e-5)


def test_the_flag_reaches_the_config_and_bad_units_are_refused():
    parser = argparse.ArgumentParser()
    add_train_arguments(parser)
    for flags, units in (
        (["--loss-units", "pixels"], "pixels"),
        ([], "depth"),
        (["--loss-units", "percent"], "percent"),
    ):
        assert config_from_args(parser.parse_args(["--out", "x", *flags])).loss_units == units
    with pytest.raises(SystemExit):
        parser.parse_args(["--out", "x", "--loss-units", "mm"])
    with pytest.raises(ValueError, match="loss_units"):
        TrainConfig(loss_units="mm")
    batch, outputs = _stereo_batch(100.0, 1.0)
    with pytest.raises(ValueError, match=r"`loss_units` must be one of \('depth', 'pixels', 'percent'\), got 'mm'"):
        batch_loss(MultiStageDepthLoss(), outputs, batch, "mm")


def test_a_pixel_units_run_is_deterministic_and_differs_from_depth_units():
    config = TOY_CONFIG.replace(max_steps=3, val_every=1, epochs=2)
    first = train(config.replace(loss_units="pixels"))
    again = train(config.replace(loss_units="pixels"))
    depth = train(config)
    assert first.losses == again.losses and len(first.losses) == 3
    assert all(torch.isfinite(torch.tensor(first.losses)))
    assert first.losses[0] != pytest.approx(depth.losses[0], rel=1e-3)
    assert first.metrics[-1]["val_loss"] == again.metrics[-1]["val_loss"] != depth.metrics[-1]["val_loss"]
