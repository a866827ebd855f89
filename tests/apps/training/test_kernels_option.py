"""``--kernels``: the training run's kernel policy is a TrainConfig setting, passed to the model."""

import argparse

import pytest

from mvsblocks.apps.training import train
from mvsblocks.apps.training.config import TrainConfig
from mvsblocks.apps.training.options import add_train_arguments, config_from_args
from tests._train_toy import TOY_CONFIG


def test_the_kernels_flag_reaches_the_config():
    parser = argparse.ArgumentParser()
    add_train_arguments(parser)
    assert config_from_args(parser.parse_args(["--out", "x", "--kernels", "plain"])).kernels == "plain"
    assert config_from_args(parser.parse_args(["--out", "x"])).kernels == "fast"
    with pytest.raises(SystemExit):
        parser.parse_args(["--out", "x", "--kernels", "turbo"])


def test_unknown_kernels_are_rejected_by_name():
    with pytest.raises(ValueError, match="kernels"):
        TrainConfig(kernels="turbo")


@pytest.mark.parametrize("mode", ["plain", "fast"])
def test_the_trained_model_runs_on_the_configured_kernels(mode):
    result = train(TOY_CONFIG.replace(kernels=mode, max_steps=1, val_every=0))
    assert result.model.kernels == mode and result.step == 1
