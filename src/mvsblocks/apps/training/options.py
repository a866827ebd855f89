"""The options of ``mvsblocks train``: flags, an options file and a resumed checkpoint's options.

Every source is in the nested form of :func:`mvsblocks.settings.to_plain` (``{"model": {...}, "epochs":
4}``, what the trainer writes to ``config.json``), checked by :mod:`mvsblocks.settings`: a model field at
the top level (``{"num_hypotheses": [16, 8, 8]}``) is refused, naming the nested form to write. Keys may
use ``-`` or ``_``. Precedence, lowest first: the defaults, the resumed checkpoint's options (minus
:data:`~mvsblocks.apps.training.config.RUN_LOCAL_KEYS`), the ``--config`` file, the flags; the one options
builder (:func:`mvsblocks.apps.cli.options.options_from_args`) then makes the :class:`TrainConfig`, naming the
flag of a refused value. What is not given anywhere is the default, or derived by the config itself: a
``--sampler`` without ``--refined-loss-weights`` gets that sampler's β from
:class:`~mvsblocks.models.DDRNetConfig`'s presets.

Example:
    >>> import argparse
    >>> parser = argparse.ArgumentParser()
    >>> add_train_arguments(parser)
    >>> config = config_from_args(parser.parse_args(["--num-hypotheses", "16", "8", "8", "--epochs", "4"]))
    >>> config.model.num_hypotheses, config.epochs
    ((16, 8, 8), 4)
    >>> config_from_args(parser.parse_args(["--epochs", "0"]))
    Traceback (most recent call last):
    ...
    mvsblocks.apps.cli.options.OptionError: --epochs: `epochs` must be an integer >= 1, got 0
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from pathlib import Path
from typing import Any, Optional, Union

from mvsblocks import settings
from mvsblocks.apps.cli import options as cli_options
from mvsblocks.apps.training.checkpoint import read_training_checkpoint
from mvsblocks.apps.training.config import GROUPS, RUN_LOCAL_KEYS, TrainConfig
from mvsblocks.apps.training.loop import Progress, TrainResult, train
from mvsblocks.models.config import DDRNetConfig

__all__ = [
    "add_train_arguments",
    "config_from_args",
    "load_config_file",
    "options_table",
    "run_from_args",
    "stored_options",
]


def load_config_file(path: Union[str, os.PathLike]) -> dict[str, Any]:
    """Read a JSON options file in the nested form into checked options (a nested dict of the given fields).

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a JSON object, unknown keys (a model field at the top level names the nested form),
            or wrong types; the message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file not found: {path}")
    try:
        with open(path, encoding="utf-8") as handle:
            values = json.load(handle)
    except json.JSONDecodeError as error:
        raise ValueError(f"config file {path} is not valid JSON: {error}") from error
    if not isinstance(values, dict):
        raise ValueError(f"config file {path} must hold one JSON object of options, got {type(values).__name__}")
    return settings.check_plain(TrainConfig, values, f"config file {path}")


def stored_options(resume: Union[str, os.PathLike]) -> dict[str, Any]:
    """The options stored in the checkpoint to resume (a file or a run folder), run-local ones dropped.

    Raises:
        FileNotFoundError, ValueError: see :func:`read_training_checkpoint`; stored options that are not
            in the nested form, or bad.
    """
    payload = read_training_checkpoint(resume, mmap=True)
    values = settings.check_plain(TrainConfig, payload["train_config"], f"checkpoint {payload['path']}")
    return {k: v for k, v in values.items() if k not in RUN_LOCAL_KEYS}


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``mvsblocks train`` options to ``parser``: ``--config`` and one flag per setting.

    Options not given on the command line are absent from the parsed namespace (``argparse.SUPPRESS``),
    so :func:`config_from_args` can tell them from the file's and the checkpoint's values.
    """
    parser.add_argument(
        "--config",
        default=argparse.SUPPRESS,
        metavar="FILE",
        help='JSON file of options in the nested form ({"model": {...}, "epochs": 4}, as in a run\'s config.json) '
        "(default: none)",
    )
    cli_options.add_arguments(parser, TrainConfig)


def options_table() -> str:
    """The Markdown tables of the ``mvsblocks train`` options, one per group (as in ``docs/training.md``)."""
    tables = [f"**{group}**\n\n" + settings.options_table(TrainConfig, group=group) for group in GROUPS]
    model = next(field for field in dataclasses.fields(TrainConfig) if field.name == "model")
    tables.append(f"**model**: {settings.field_help(model)}\n\n" + settings.options_table(DDRNetConfig))
    return "\n".join(tables)


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The :class:`TrainConfig` of parsed ``mvsblocks train`` arguments.

    Precedence: defaults < the resumed checkpoint's options < ``--config`` file < flags.

    Raises:
        ValueError: unknown keys or bad values in the file or the checkpoint (naming it);
            :class:`~mvsblocks.apps.cli.options.OptionError` for a value refused from a flag (naming the flag).
    """
    file_path = getattr(args, "config", None)
    from_file = load_config_file(file_path) if file_path else {}
    resume = getattr(args, "resume", from_file.get("resume"))
    stored = stored_options(resume) if resume else {}
    return cli_options.options_from_args(TrainConfig, args, base=[("checkpoint", stored), ("config file", from_file)])


def run_from_args(args: argparse.Namespace, progress: Optional[Progress] = None) -> TrainResult:
    """``mvsblocks train``: train the :class:`TrainConfig` of parsed arguments (:func:`config_from_args`).

    Raises:
        FileExistsError, FileNotFoundError, ValueError: see :func:`train` (the CLI reports them).
    """
    config = config_from_args(args)
    if config.out is None and config.resume is None:
        raise ValueError("pass --out DIR (the run folder), or --resume a checkpoint to continue its run")
    return train(config, progress=progress)
