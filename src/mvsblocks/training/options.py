"""The options of ``mvsblocks train``: flags, options files and a resumed checkpoint's options.

Every source gives a *flat option dict*, :class:`TrainConfig`'s own fields and the model's
:class:`DDRNetConfig` fields side by side (``{"epochs": 4, "num_hypotheses": (16, 8, 8)}``), checked and
converted by :mod:`mvsblocks.settings`. Files and stored options may be nested
(``{"model": {...}, "epochs": 4}``, what the trainer writes) or flat (hand-written files, old checkpoints),
with ``-`` or ``_`` in the keys. Precedence, lowest first: the defaults, the resumed checkpoint's options
(minus :data:`RUN_LOCAL_KEYS`), the ``--config`` file, the flags; :func:`config_from_options` then builds
the :class:`TrainConfig` (applying :func:`model_from_options`'s sampler rule).

Example:
    >>> flat_options({"model": {"num_hypotheses": [16, 8, 8]}, "epochs": 4})
    {'epochs': 4, 'num_hypotheses': (16, 8, 8)}
    >>> config_from_options({"sampler": "fixed"}).model.refined_loss_weights
    ()
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Optional, Union

from mvsblocks import settings
from mvsblocks.models.config import DDRNetConfig
from mvsblocks.training.checkpoint import read_training_checkpoint
from mvsblocks.training.config import LEGACY_NULLABLE, MODEL_KEYS, RUN_LOCAL_KEYS, TrainConfig, model_from_options
from mvsblocks.training.loop import Progress, TrainResult, train

__all__ = [
    "add_train_arguments",
    "config_from_args",
    "config_from_options",
    "flat_options",
    "load_config_file",
    "options_table",
    "run_from_args",
    "stored_options",
]

_OWN_KEYS = frozenset(f.name for f in dataclasses.fields(TrainConfig)) - {"model"}

_RUN = ("out", "resume", "init_weights", "force", "device")
_DATA = ("data", "layout", "scans", "val_scans", "val_fraction", "interval_scale", "resize", "train_size")
_DATA += ("val_size", "data_seed", "height", "width", "views", "num_depth", "scenes", "mixed_shapes")
_OPTIMISATION = tuple(f.name for f in dataclasses.fields(TrainConfig) if f.name in _OWN_KEYS - set(_RUN + _DATA))
_GROUPS = {"run": _RUN, "data": _DATA, "optimisation": _OPTIMISATION}
_VALID_KEYS = _OWN_KEYS | MODEL_KEYS | {"model"}
_MODEL_GROUP = (
    "DDRNetConfig fields. A --sampler given without --refined-loss-weights gets that sampler's β: none for "
    "the baselines fixed and variance (CasMVSNet's loss), (3, 0) for learned."
)


def flat_options(values: Mapping[str, Any], source: str = "options") -> dict[str, Any]:
    """Check and convert nested or flat options into one flat option dict.

    Raises:
        ValueError: not an object, unknown keys, a key given both flat and under ``model``, or a value of
            the wrong type (the message names ``source`` and the key).
    """
    if not isinstance(values, Mapping):
        raise ValueError(f"{source} must hold one JSON object of options, got {type(values).__name__}")
    given = {str(key).replace("-", "_"): value for key, value in values.items()}
    nested = given.pop("model", {})
    unknown = sorted(str(k) for k in values if str(k).replace("-", "_") not in _VALID_KEYS)
    if unknown:
        raise ValueError(f"{source}: unknown key(s) {unknown}; valid keys are {sorted(_VALID_KEYS)}")
    if not isinstance(nested, Mapping):
        raise ValueError(f"{source}: `model` must be an object of DDRNetConfig fields, got {nested!r}")
    flat_model = {k: v for k, v in given.items() if k in MODEL_KEYS and not (k in LEGACY_NULLABLE and v is None)}
    twice = sorted(set(flat_model) & {str(k).replace("-", "_") for k in nested})
    if twice:
        raise ValueError(f"{source}: {twice} given both at the top level and under `model`")
    own = settings.coerce_fields(TrainConfig, {k: v for k, v in given.items() if k in _OWN_KEYS}, source)
    model = settings.coerce_fields(DDRNetConfig, {**nested, **flat_model}, source)
    return {**own, **model}


def config_from_options(values: Mapping[str, Any]) -> TrainConfig:
    """The :class:`TrainConfig` of a flat option dict (the sampler rule of :func:`model_from_options`)."""
    own = {k: v for k, v in values.items() if k not in MODEL_KEYS}
    model = {k: v for k, v in values.items() if k in MODEL_KEYS}
    return TrainConfig(model=model_from_options(model), **own)


def load_config_file(path: Union[str, os.PathLike]) -> dict[str, Any]:
    """Read a JSON options file (nested or flat) into a checked flat option dict.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a JSON object, unknown keys or wrong types (the message names the file).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file not found: {path}")
    try:
        with open(path, encoding="utf-8") as handle:
            values = json.load(handle)
    except json.JSONDecodeError as error:
        raise ValueError(f"config file {path} is not valid JSON: {error}") from error
    return flat_options(values, f"config file {path}")


def stored_options(resume: Union[str, os.PathLike]) -> dict[str, Any]:
    """The flat options stored in the checkpoint to resume (a file or a run folder), run-local ones dropped.

    Raises:
        FileNotFoundError, ValueError: see :func:`read_training_checkpoint`; bad stored options.
    """
    payload = read_training_checkpoint(resume, mmap=True)
    values = flat_options(payload["train_config"], f"checkpoint {payload['path']}")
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
        help='JSON file of options, nested ({"model": {...}, "epochs": 4}, as in a run\'s config.json) or flat '
        "(default: none)",
    )
    for title, names in _GROUPS.items():
        settings.add_arguments(parser.add_argument_group(title), TrainConfig, skip=_OWN_KEYS - set(names))
    settings.add_arguments(parser.add_argument_group("model", _MODEL_GROUP), DDRNetConfig)


def options_table() -> str:
    """The Markdown tables of the ``mvsblocks train`` options, one per group (as in ``docs/training.md``)."""
    tables = [
        f"**{title}**\n\n" + settings.options_table(TrainConfig, skip=_OWN_KEYS - set(names))
        for title, names in _GROUPS.items()
    ]
    tables.append(f"**model**: {_MODEL_GROUP}\n\n" + settings.options_table(DDRNetConfig))
    return "\n".join(tables)


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The :class:`TrainConfig` of parsed ``mvsblocks train`` arguments.

    Precedence: defaults < the resumed checkpoint's options < ``--config`` file < flags.

    Raises:
        ValueError: unknown keys or bad values in the file, or bad option values.
    """
    given = flat_options({k: v for k, v in vars(args).items() if k in _OWN_KEYS | MODEL_KEYS}, "command line")
    file_path = getattr(args, "config", None)
    from_file = load_config_file(file_path) if file_path else {}
    resume = given.get("resume", from_file.get("resume"))
    values = stored_options(resume) if resume else {}
    values.update(from_file)
    values.update(given)
    return config_from_options(values)


def run_from_args(args: argparse.Namespace, progress: Optional[Progress] = None) -> TrainResult:
    """``mvsblocks train``: train the :class:`TrainConfig` of parsed arguments (:func:`config_from_args`).

    Raises:
        FileExistsError, FileNotFoundError, ValueError: see :func:`train` (the CLI reports them).
    """
    config = config_from_args(args)
    if config.out is None and config.resume is None:
        raise ValueError("pass --out DIR (the run folder), or --resume a checkpoint to continue its run")
    return train(config, progress=progress)
