"""Deprecated: use :mod:`mvsblocks.training` (the same names, and :func:`~mvsblocks.training.run_from_args`)."""

from __future__ import annotations

import argparse
import warnings
from typing import Optional

from mvsblocks.training import (
    METRICS_FILE,
    PAPER_MILESTONE_FRACTIONS,
    Progress,
    TrainConfig,
    TrainResult,
    add_train_arguments,
    config_from_args,
    load_config_file,
    lr_milestones,
    model_config_from_dict,
    read_training_checkpoint,
    run_from_args,
    train,
)

__all__ = [
    "METRICS_FILE",
    "PAPER_MILESTONE_FRACTIONS",
    "TrainConfig",
    "TrainResult",
    "add_train_arguments",
    "config_from_args",
    "load_config_file",
    "lr_milestones",
    "model_config_from_dict",
    "read_training_checkpoint",
    "run_training",
    "train",
]

warnings.warn("mvsblocks.train is deprecated; use mvsblocks.training", DeprecationWarning, stacklevel=2)


def run_training(args: argparse.Namespace, progress: Optional[Progress] = None) -> int:
    """Deprecated: :func:`mvsblocks.training.run_from_args`, returning the exit status (0)."""
    run_from_args(args, progress=progress)
    return 0
