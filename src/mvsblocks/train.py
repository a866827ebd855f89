"""Training DDRNet (and the CasMVSNet / UCSNet baselines): ``mvsblocks train`` and :func:`train`.

Programmatic use::

    from mvsblocks.train import TrainConfig, train
    result = train(TrainConfig(out="runs/toy", num_hypotheses=(16, 8, 8), height=64, width=64, epochs=2))
    result.checkpoint, result.metrics[-1]["mae"]

Command line: ``mvsblocks train --out runs/toy --data synthetic --epochs 2`` (see ``docs/training.md``),
also under ``torchrun --nproc_per_node=N -m mvsblocks train ...``. Every flag maps onto a
:class:`TrainConfig` field; ``--config file.json`` supplies fields too, and flags given on the command
line override it. When resuming, the checkpoint's stored options are the base (except the run-local
``resume``, ``force``, ``max_steps``, ``device``, ``num_workers`` and ``out``).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
from typing import Any, Optional

import torch

from mvsblocks.training.checkpoint import latest_checkpoint, model_config_from_dict, read_training_checkpoint
from mvsblocks.training.config import (
    PAPER_MILESTONE_FRACTIONS,
    RUN_LOCAL_KEYS,
    TrainConfig,
    config_from_mapping,
    load_config_file,
    lr_milestones,
)
from mvsblocks.training.loop import METRICS_FILE, Progress, TrainResult, train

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

logger = logging.getLogger("mvsblocks.train")

_DEFAULTS = TrainConfig()


def _help(text: str, field: str) -> str:
    return f"{text} (default: {getattr(_DEFAULTS, field)})"


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``mvsblocks train`` options to ``parser``.

    Options not given on the command line are absent from the parsed namespace (``argparse.SUPPRESS``),
    so :func:`config_from_args` can tell them from the config file's and the checkpoint's values.
    """
    s = argparse.SUPPRESS
    bool_flag = argparse.BooleanOptionalAction
    parser.add_argument("--config", default=s, metavar="FILE", help="JSON file of options (TrainConfig fields)")
    run = parser.add_argument_group("run")
    run.add_argument("--out", default=s, metavar="DIR", help="run folder: checkpoints, metrics.jsonl, config.json")
    run.add_argument("--resume", default=s, metavar="PATH", help="checkpoint file, or run folder (its latest)")
    run.add_argument(
        "--force", action="store_true", default=s, help="overwrite checkpoints and accept a non-empty run folder"
    )
    run.add_argument("--device", choices=("cpu", "cuda"), default=s, help="default: cuda when available")

    model = parser.add_argument_group("model")
    model.add_argument(
        "--sampler",
        choices=("learned", "fixed", "variance"),
        default=s,
        help=_help("DDR-Net / CasMVSNet / UCSNet", "sampler"),
    )
    model.add_argument(
        "--num-hypotheses", type=int, nargs="+", default=s, metavar="D", help=_help("D_k", "num_hypotheses")
    )
    model.add_argument(
        "--interval-ratios", type=float, nargs="+", default=s, metavar="R", help=_help("r_k", "interval_ratios")
    )
    model.add_argument(
        "--clamp", choices=("always", "official", "never"), default=s, help=_help("range clamping", "clamp")
    )
    model.add_argument(
        "--soft-temperature", type=float, default=s, metavar="T", help="soft clamp of the refined depth (default: hard)"
    )
    model.add_argument("--rem-plain-last", action=bool_flag, default=s, help="REM ends in a plain conv, C in (0, 1)")
    model.add_argument("--depth-loss-weights", type=float, nargs="+", default=s, metavar="A", help="alpha_k (0.5 1 2)")
    model.add_argument(
        "--refined-loss-weights",
        type=float,
        nargs="*",
        default=s,
        metavar="B",
        help="beta_k (default: 3 0 for the learned sampler, none for the baselines)",
    )

    data = parser.add_argument_group("data")
    data.add_argument("--data", default=s, metavar="synthetic|PATH", help=_help("generated scenes or a folder", "data"))
    data.add_argument("--layout", choices=("eval", "dtu_train"), default=s, help=_help("folder layout", "layout"))
    data.add_argument("--scans", nargs="+", default=s, metavar="SCAN", help="training scans, or one list file")
    data.add_argument("--val-scans", nargs="+", default=s, metavar="SCAN", help="validation scans, or one list file")
    data.add_argument(
        "--val-fraction", type=float, default=s, help=_help("held out without --val-scans", "val_fraction")
    )
    data.add_argument("--interval-scale", type=float, default=s, help=_help("cam interval factor", "interval_scale"))
    data.add_argument("--resize", type=int, nargs=2, default=s, metavar=("H", "W"), help="resize folder images")
    data.add_argument("--train-size", type=int, default=s, help=_help("synthetic training items", "train_size"))
    data.add_argument("--val-size", type=int, default=s, help=_help("synthetic validation items", "val_size"))
    data.add_argument("--data-seed", type=int, default=s, help=_help("synthetic scenes (validation: +1)", "data_seed"))
    data.add_argument("--height", type=int, default=s, help=_help("synthetic height", "height"))
    data.add_argument("--width", type=int, default=s, help=_help("synthetic width", "width"))
    data.add_argument("--views", type=int, default=s, help=_help("views per sample", "views"))
    data.add_argument("--num-depth", type=int, default=s, help=_help("D0 of depth_values", "num_depth"))

    opt = parser.add_argument_group("optimisation")
    opt.add_argument("--epochs", type=int, default=s, help=_help("epochs", "epochs"))
    opt.add_argument("--batch-size", type=int, default=s, help=_help("items per step and process", "batch_size"))
    opt.add_argument("--lr", type=float, default=s, help=_help("Adam LR, halved at the scaled milestones", "lr"))
    opt.add_argument("--max-steps", type=int, default=s, help="stop after this many steps in total")
    opt.add_argument("--seed", type=int, default=s, help=_help("seed", "seed"))
    opt.add_argument("--val-every", type=int, default=s, help=_help("validate every N epochs (0: never)", "val_every"))
    opt.add_argument(
        "--workers", dest="num_workers", type=int, default=s, help=_help("DataLoader workers", "num_workers")
    )
    opt.add_argument("--sync-bn", action=bool_flag, default=s, help="SyncBatchNorm in distributed CUDA runs")


def _stored_options(resume: str) -> dict[str, Any]:
    """The training options stored in the checkpoint to resume (run-local ones dropped)."""
    from pathlib import Path

    path = Path(resume)
    if path.is_dir():
        path = latest_checkpoint(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint to resume from not found: {path}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
    except Exception as error:
        raise ValueError(f"{path} is not a loadable torch checkpoint (weights_only=True): {error}") from error
    stored = payload.get("train_config") if isinstance(payload, dict) else None
    if not isinstance(stored, dict):
        raise ValueError(f"{path} cannot be resumed: it holds no `train_config` (not written by mvsblocks train)")
    values = config_from_mapping(stored, f"checkpoint {path}")
    return {k: v for k, v in values.items() if k not in RUN_LOCAL_KEYS}


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The :class:`TrainConfig` of parsed ``mvsblocks train`` arguments.

    Precedence: defaults < the resumed checkpoint's options < ``--config`` file < flags.

    Raises:
        ValueError: unknown keys or bad values in the file, or bad option values.
    """
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    given = {k: v for k, v in vars(args).items() if k in names}
    file_path = getattr(args, "config", None)
    from_file = load_config_file(file_path) if file_path else {}
    resume = given.get("resume", from_file.get("resume"))
    values: dict[str, Any] = _stored_options(resume) if resume else {}
    values.update(from_file)
    values.update(given)
    return TrainConfig(**values)


def run_training(args: argparse.Namespace, progress: Optional[Progress] = None) -> int:
    """Run ``mvsblocks train`` from parsed arguments; returns the exit status (0).

    Raises:
        FileExistsError, FileNotFoundError, ValueError: see :func:`train` (the CLI reports them).
    """
    config = config_from_args(args)
    if config.out is None and config.resume is None:
        raise ValueError("pass --out DIR (the run folder), or --resume a checkpoint to continue its run")
    result: TrainResult = train(config, progress=progress)
    logger.info(
        "trained to epoch %d, step %d; last checkpoint %s",
        result.epoch + 1,
        result.step,
        result.checkpoint,
    )
    return 0
