"""Official checkpoints: safe loading (checked before allocation), hypothesis counts, the grid_sample choice."""

import time

import pytest
import torch

import mvsblocks.models.checkpoint as checkpoint_module
import mvsblocks.models.official as official_module
from mvsblocks.models import (
    CheckpointError,
    DDRNet,
    DDRNetConfig,
    load_checkpoint_file,
    load_official_checkpoint,
    official_config_for,
)
from tests.models.reference import golden as load_golden


@pytest.fixture(scope="module")
def ddr_sd():
    torch.manual_seed(0)
    return DDRNet(DDRNetConfig.official_ddrnet()).official_state_dict()


@pytest.fixture(scope="module")
def cas_sd():
    torch.manual_seed(0)
    return DDRNet(DDRNetConfig.official_casmvsnet()).official_state_dict()


def _with(sd, **entries):
    out = dict(sd)
    out.update(entries)
    return out


@pytest.mark.parametrize(
    "entries, match",
    [
        ({"cost_regularization.99999999.prob.weight": torch.zeros(1)}, "stage"),
        ({"cost_regularization.5.prob.weight": torch.zeros(1)}, "expected 0..N-1"),
        ({"REM.0.conv0.conv.weight": torch.zeros(16, 4096, 3, 3)}, "not a plausible hypothesis count"),
        ({"feature.conv0.0.conv.weight": torch.zeros(100000, 3, 1, 1)}, "not a plausible FPN width"),
        ({"cost_regularization.0.conv0.conv.weight": torch.zeros(5000, 32, 1, 1, 1)}, "not a plausible 3D U-Net width"),
    ],
)
def test_absurd_shapes_are_refused_before_a_model_is_built(ddr_sd, entries, match, monkeypatch):
    built = []
    monkeypatch.setattr(official_module, "DDRNet", lambda config: built.append(config))
    start = time.perf_counter()
    with pytest.raises(CheckpointError, match=match):
        load_official_checkpoint(_with(ddr_sd, **entries))
    assert not built and time.perf_counter() - start < 2.0


def test_mismatches_are_found_on_a_meta_skeleton_first(ddr_sd, monkeypatch):
    devices = []
    real = official_module.DDRNet

    def spy(config):
        devices.append(torch.empty(0).device.type)
        return real(config)

    monkeypatch.setattr(official_module, "DDRNet", spy)
    bad = _with(ddr_sd, **{"cost_regularization.1.prob.weight": torch.zeros(1, 8, 3, 3, 2)})
    with pytest.raises(CheckpointError, match=r"shape mismatches.*stages\.1\.regularizer\.prob\.weight"):
        load_official_checkpoint(bad)
    assert devices == ["meta"]  # the real model was never allocated
    for key, value, match in [
        ("cost_regularization.0.prob.weight", torch.zeros(1, 8, 3, 3, 3, dtype=torch.int32), "dtype mismatches"),
        ("cost_regularization.0.prob.weight", torch.full((1, 8, 3, 3, 3), float("nan")), "NaN or inf"),
        ("feature.conv0.0.bn.num_batches_tracked", torch.zeros(()), "dtype mismatches"),
    ]:
        with pytest.raises(CheckpointError, match=match):
            load_official_checkpoint(_with(ddr_sd, **{key: value}))


def test_crafted_payloads(tmp_path, ddr_sd):
    with pytest.raises(CheckpointError, match="more than any model"):
        load_official_checkpoint({f"k{i}": torch.zeros(()) for i in range(checkpoint_module.MAX_ENTRIES + 1)})
    with pytest.raises(CheckpointError, match="not dense tensors"):
        load_official_checkpoint(_with(ddr_sd, extra=torch.zeros(2, 2).to_sparse()))
    with pytest.raises(CheckpointError, match="malformed"):
        official_config_for(_with(ddr_sd, **{"stages.x.rem.w": torch.zeros(1)}), "ddrnet")


def test_files_are_memory_mapped(tmp_path, ddr_sd, monkeypatch):
    path = tmp_path / "model.ckpt"
    torch.save({"epoch": 1, "model": ddr_sd, "optimizer": {}}, path)
    seen = []
    real = torch.load

    def spy(*args, **kwargs):
        seen.append((kwargs.get("mmap"), kwargs.get("weights_only")))
        return real(*args, **kwargs)

    monkeypatch.setattr(checkpoint_module.torch, "load", spy)
    assert set(load_checkpoint_file(path)) == set(ddr_sd)
    model = load_official_checkpoint(path)
    assert seen == [(True, True), (True, True)]
    assert torch.equal(model.official_state_dict()["REM.0.conv0.conv.weight"], ddr_sd["REM.0.conv0.conv.weight"])


def test_hypotheses_inferred_from_rem_and_overrides_checked():
    torch.manual_seed(0)
    sd = DDRNet(DDRNetConfig.official_ddrnet(num_hypotheses=(32, 16, 8))).official_state_dict()
    assert load_official_checkpoint(sd).config.num_hypotheses == (32, 16, 8)
    assert load_official_checkpoint(sd, num_hypotheses=(32, 16, 24)).config.num_hypotheses == (32, 16, 24)
    with pytest.raises(CheckpointError, match=r"contradicts the checkpoint: REM 0 takes 32 input channels"):
        load_official_checkpoint(sd, num_hypotheses=(48, 16, 8))
    with pytest.raises(CheckpointError, match="has 2 entries but the checkpoint has 3 stages"):
        load_official_checkpoint(sd, num_hypotheses=(32, 16))


def test_casmvsnet_hypotheses_default_to_official_and_accept_an_override(cas_sd):
    assert load_official_checkpoint(cas_sd).config.num_hypotheses == (48, 32, 8)
    model = load_official_checkpoint(cas_sd, num_hypotheses=(64, 32, 16))
    assert model.config.num_hypotheses == (64, 32, 16) and model.stages[0].num_hypotheses == 64
    assert model.config.sampler == "fixed" and model.config.refined_loss_weights == ()


def test_grid_sample_option(ddr_sd):
    assert load_official_checkpoint(ddr_sd).config.align_corners is True
    assert load_official_checkpoint(ddr_sd, grid_sample="torch>=1.3").config.align_corners is False
    with pytest.raises(ValueError, match="`grid_sample` must be one of"):
        load_official_checkpoint(ddr_sd, grid_sample="new")
    with pytest.raises(ValueError, match="contradicts `grid_sample"):
        load_official_checkpoint(ddr_sd, align_corners=False)


@pytest.mark.parametrize("kind", ["ddrnet", "casmvsnet"])
def test_the_two_grid_sample_settings_give_different_outputs(kind):
    golden = load_golden()  # vendored under tests/models/reference; a missing file fails
    inputs = golden["inputs"]
    expected = golden[kind]["stages"]["stage1"]["depth"]
    model = load_official_checkpoint(golden[kind]["state_dict"], grid_sample="torch>=1.3")
    with torch.no_grad():
        depth = model(inputs["imgs"], inputs["proj_matrices"], inputs["depth_values"])["stage1"]["depth"]
    # the default ("trained") reproduces these golden vectors (tests/models/test_golden.py); the half-pixel
    # warp of the official scripts under torch >= 1.3 does not
    assert ((depth - expected).abs().max() / expected.abs().max()).item() > 1e-3
