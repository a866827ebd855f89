"""``init_weights``: a new run starts from shipped weights or a checkpoint's model, nothing else of it."""

from __future__ import annotations

import argparse
import contextlib
import json
import logging

import pytest
import torch

from mvsblocks.apps.cli import main
from mvsblocks.apps.training import read_training_checkpoint, train
from mvsblocks.apps.training.distributed import setup, teardown
from mvsblocks.apps.training.options import add_train_arguments, config_from_args
from mvsblocks.apps.training.state import build_state
from mvsblocks.models import DDRNet, DDRNetConfig
from mvsblocks.validation import RangeError
from tests._train_toy import TOY_CONFIG

pytestmark = pytest.mark.usefixtures("one_thread")

TOY = TOY_CONFIG.replace(val_every=0)
#: the shipped weights' architecture (the default model) at the toy's sizes
SHIPPED_TOY = TOY.replace(model=DDRNetConfig(), train_size=2, batch_size=1)


@contextlib.contextmanager
def _state(config):
    """The :class:`TrainState` of ``config`` before its first step."""
    ctx = setup(config.device)
    try:
        yield build_state(config, ctx)
    finally:
        teardown(ctx)


def _assert_same_weights(state_dict, expected):
    assert state_dict.keys() == expected.keys()
    for key, value in state_dict.items():
        assert torch.equal(value, expected[key]), key


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """A toy run folder that stopped after one step: its checkpoint is the weights to start from."""
    run = tmp_path_factory.mktemp("source") / "run"
    result = train(TOY.replace(out=str(run), max_steps=1))
    return run, result.checkpoint


def test_a_run_from_shipped_weights_starts_with_exactly_those_weights(tmp_path):
    config = SHIPPED_TOY.replace(out=str(tmp_path / "run"), init_weights="synthetic-v1", seed=3)
    with _state(config) as state:
        after_init = torch.get_rng_state()
        _assert_same_weights(state.model.state_dict(), DDRNet.pretrained("synthetic-v1").state_dict())
        assert (state.step, state.start_epoch, state.skip) == (0, 0, 0)
        assert state.optimizer.state_dict()["state"] == {}  # a fresh optimiser
    assert json.loads((tmp_path / "run" / "config.json").read_text())["init_weights"] == "synthetic-v1"
    with _state(config.replace(out=None, init_weights=None)) as plain:
        assert torch.equal(torch.get_rng_state(), after_init)  # reading the weights draws nothing
        assert not torch.equal(plain.model.stages[0].rem.conv0.conv.weight, state.model.stages[0].rem.conv0.conv.weight)


def test_a_run_from_a_checkpoint_takes_its_model_not_its_optimiser_nor_its_step(source, tmp_path):
    run, checkpoint = source
    stored = read_training_checkpoint(checkpoint)
    assert stored["step"] == 1 and stored["optimizer"]["state"]
    with _state(TOY.replace(init_weights=str(run))) as state:  # a run folder: its latest checkpoint
        _assert_same_weights(state.model.state_dict(), stored["model"])
        assert (state.step, state.start_epoch) == (0, 0) and state.optimizer.state_dict()["state"] == {}
    result = train(TOY.replace(out=str(tmp_path / "new"), init_weights=str(checkpoint), max_steps=2))
    assert result.step == 2 and all(torch.isfinite(torch.tensor(result.losses)))
    written = read_training_checkpoint(result.checkpoint)
    assert written["train_config"]["init_weights"] == str(checkpoint)  # recorded with the run


def test_official_and_bare_state_dicts_load_on_their_weights_alone(tmp_path):
    weights = DDRNet(TOY.model).official_state_dict()  # official key names, no config stored
    torch.save({"epoch": 0, "model": weights, "optimizer": {}}, tmp_path / "official.ckpt")
    torch.save(weights, tmp_path / "bare.pt")
    for name in ("official.ckpt", "bare.pt"):
        with _state(TOY.replace(init_weights=str(tmp_path / name))) as state:
            _assert_same_weights(state.model.official_state_dict(), weights)


def test_weights_of_another_architecture_are_refused_naming_the_flag_and_the_mismatch(source, tmp_path, capsys):
    run = tmp_path / "run"
    with pytest.raises(ValueError, match=r"`init_weights` 'synthetic-v1'.*num_hypotheses.*\(48, 32, 8\)") as info:
        train(TOY.replace(out=str(run), init_weights="synthetic-v1"))
    assert isinstance(info.value, RangeError) and info.value.argument == "init_weights"  # the command names its flag
    assert "shape mismatches" in str(info.value) and "stages.0.rem" in str(info.value)
    assert not run.exists()  # refused before the run folder is written
    other = TOY.replace(model=TOY.model.replace(aggregation="groupwise_correlation"), init_weights=str(source[1]))
    with pytest.raises(ValueError, match=r"`init_weights`.*aggregation.*'variance' vs now 'groupwise_correlation'"):
        train(other)
    toy = ["--device", "cpu", "--height", "32", "--width", "64", "--views", "2", "--num-depth", "32"]
    toy += ["--num-hypotheses", "16", "8", "8", "--train-size", "2", "--val-size", "0", "--epochs", "1"]
    assert main(["train", "--out", str(run), "--init-weights", "synthetic-v1", *toy]) == 2
    assert "error: --init-weights: `init_weights` 'synthetic-v1'" in capsys.readouterr().err


def test_unknown_weights_name_the_shipped_ones(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"--init-weights 'synthetic-v9'.*synthetic, synthetic-v1"):
        train(TOY.replace(init_weights="synthetic-v9"))
    (tmp_path / "notes.pt").write_text("not a checkpoint")
    with pytest.raises(ValueError, match="notes.pt is not a loadable torch checkpoint"):
        train(TOY.replace(init_weights=str(tmp_path / "notes.pt")))
    with pytest.raises(ValueError, match="init_weights"):
        TOY.replace(init_weights="")


def test_fields_that_keep_the_architecture_may_differ_with_a_warning(source, caplog):
    config = TOY.replace(model=TOY.model.replace(range_scale=1.0), init_weights=str(source[1]))
    with caplog.at_level(logging.WARNING, logger="mvsblocks.train"), _state(config) as state:
        _assert_same_weights(state.model.state_dict(), read_training_checkpoint(source[1])["model"])
    assert "range_scale: checkpoint 1.5 vs now 1.0" in caplog.text


def test_a_resumed_run_keeps_its_checkpoint_weights_and_its_init_weights_option(source, tmp_path):
    start = str(source[1])
    full = train(TOY.replace(out=str(tmp_path / "full"), init_weights=start, max_steps=3))
    split = tmp_path / "split"
    train(TOY.replace(out=str(split), init_weights=start, max_steps=1))
    parser = argparse.ArgumentParser()
    add_train_arguments(parser)
    inherited = config_from_args(parser.parse_args(["--resume", str(split), "--max-steps", "3", "--device", "cpu"]))
    assert inherited.init_weights == start  # stored with the run, not run-local
    resumed = train(inherited)  # the checkpoint's weights, not the initial ones again
    assert resumed.step == 3 and resumed.losses == full.losses[1:]
    assert read_training_checkpoint(resumed.checkpoint)["train_config"]["init_weights"] == start
    with pytest.raises(ValueError, match=r"`init_weights` 'synthetic-v1' with `resume`.*started from `init_weights`"):
        train(inherited.replace(init_weights="synthetic-v1", max_steps=4, force=True))
    plain = tmp_path / "plain"
    train(TOY.replace(out=str(plain), max_steps=1))
    with pytest.raises(ValueError, match="started without `init_weights`"):
        train(TOY.replace(resume=str(plain), init_weights=start, max_steps=2))
    assert train(TOY.replace(resume=str(plain), max_steps=2)).step == 2  # unset on resume: nothing to check
