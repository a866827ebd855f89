"""The frozen :class:`TrainConfig` of ``mvsblocks train``, its JSON file form and the LR schedule.

Every option of the trainer lives in :class:`TrainConfig`. The command line maps onto it (``--num-hypotheses``
→ ``num_hypotheses``), and so does a ``--config file.json`` whose keys are the field names (``-`` and ``_``
both accepted). Precedence: the defaults, then (when resuming from the command line) the checkpoint's
stored options, then the file, then the flags given on the command line.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional, Union

from mvsblocks._checks import check_choice
from mvsblocks.models.config import CLAMP_POLICIES, DDRNetConfig

__all__ = [
    "PAPER_MILESTONE_FRACTIONS",
    "RUN_LOCAL_KEYS",
    "TrainConfig",
    "config_from_mapping",
    "load_config_file",
    "lr_milestones",
]

#: The paper halves the learning rate at epochs 10, 12 and 14 of 16.
PAPER_MILESTONE_FRACTIONS = (10 / 16, 12 / 16, 14 / 16)

#: Options that belong to one invocation and are never inherited from a checkpoint on resume.
RUN_LOCAL_KEYS = frozenset({"resume", "force", "max_steps", "device", "num_workers", "out"})

_SAMPLERS = ("learned", "fixed", "variance")
_LAYOUTS = ("eval", "dtu_train")
_DEVICES = ("cpu", "cuda")


def lr_milestones(epochs: int, fractions: Sequence[float] = PAPER_MILESTONE_FRACTIONS) -> tuple[int, ...]:
    """The paper's LR milestones scaled to a run of ``epochs``: ``round_half_up(epochs · f)`` per fraction.

    At 16 epochs this is the paper's ``(10, 12, 14)``. Short runs may repeat a milestone (the LR is then
    halved once per repeat) or put one at ``epochs`` (it never takes effect).

    Example:
        >>> lr_milestones(16), lr_milestones(8), lr_milestones(4)
        ((10, 12, 14), (5, 6, 7), (3, 3, 4))
    """
    if isinstance(epochs, bool) or not isinstance(epochs, int) or epochs < 1:
        raise ValueError(f"`epochs` must be a positive integer, got {epochs!r}")
    return tuple(math.floor(epochs * f + 0.5) for f in fractions)


@dataclass(frozen=True)
class TrainConfig:
    """Every option of ``mvsblocks train`` (the flag of field ``a_b`` is ``--a-b``).

    Attributes:
        out: run folder (checkpoints, ``metrics.jsonl``, ``config.json``); ``None`` writes nothing
            (programmatic use only; the command needs it, or a ``resume`` checkpoint whose folder is used).
        resume: a checkpoint file, or a run folder (its latest checkpoint), to resume from.
        force: overwrite existing checkpoint files and accept a non-empty run folder.
        sampler: ``"learned"`` (DDR-Net), ``"fixed"`` (CasMVSNet) or ``"variance"`` (UCSNet).
        num_hypotheses: ``D_k`` per stage.
        interval_ratios: ``r_k`` per stage.
        clamp: range clamping policy (see :class:`DDRNetConfig`).
        soft_temperature: soft clamp window of the refined depth (``None``: the official hard clamp).
        rem_plain_last: REM's last layer is a plain conv (``C`` in (0, 1)).
        depth_loss_weights: ``α_k`` (``None``: the model's default (0.5, 1, 2)).
        refined_loss_weights: ``β_k`` (``None``: (3, 0) for the learned sampler, none for the baselines,
            whose loss is then CasMVSNet's).
        data: ``"synthetic"`` or a dataset folder.
        layout: ``"eval"`` or ``"dtu_train"`` (folder data).
        scans: training scans (names, or one list file); ``None``: every scan in the folder minus the
            validation ones.
        val_scans: validation scans; ``None``: the last ``ceil(val_fraction · n)`` scans are held out
            (with a single scan, its last samples are).
        val_fraction: share held out when ``val_scans`` is not given.
        interval_scale: multiplies the cams' depth interval (folder data; CasMVSNet uses 1.06 on DTU).
        resize: ``(H, W)`` every folder image is resized to (``None``: native size).
        train_size: synthetic training items.
        val_size: synthetic validation items (drawn with seed ``data_seed + 1``).
        data_seed: seed of the synthetic training scenes.
        height, width: synthetic image size (multiples of 32).
        views: ``V``, reference plus source views.
        num_depth: ``D0`` of ``depth_values``.
        epochs: epochs to train.
        batch_size: items per step and per process.
        lr: Adam's learning rate, halved at :func:`lr_milestones` ``(epochs)``.
        max_steps: stop after this many optimiser steps in total (``None``: no cap).
        seed: seeds Python, NumPy, torch, the DataLoader generator and its workers.
        val_every: validate every this many epochs (and after the last); 0 disables validation.
        num_workers: DataLoader workers.
        device: ``"cpu"`` or ``"cuda"``; ``None``: CUDA when available.
        sync_bn: convert BatchNorm to SyncBatchNorm (distributed CUDA runs).
    """

    out: Optional[str] = None
    resume: Optional[str] = None
    force: bool = False
    # model
    sampler: str = "learned"
    num_hypotheses: tuple[int, ...] = (48, 32, 8)
    interval_ratios: tuple[float, ...] = (4.0, 2.0, 1.0)
    clamp: str = "always"
    soft_temperature: Optional[float] = None
    rem_plain_last: bool = False
    depth_loss_weights: Optional[tuple[float, ...]] = None
    refined_loss_weights: Optional[tuple[float, ...]] = None
    # data
    data: str = "synthetic"
    layout: str = "eval"
    scans: Optional[tuple[str, ...]] = None
    val_scans: Optional[tuple[str, ...]] = None
    val_fraction: float = 0.1
    interval_scale: float = 1.06
    resize: Optional[tuple[int, ...]] = None
    train_size: int = 64
    val_size: int = 8
    data_seed: int = 0
    height: int = 128
    width: int = 160
    views: int = 3
    num_depth: int = 192
    # optimisation
    epochs: int = 16
    batch_size: int = 2
    lr: float = 1e-3
    max_steps: Optional[int] = None
    seed: int = 0
    val_every: int = 1
    num_workers: int = 0
    device: Optional[str] = None
    sync_bn: bool = False

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, list):
                object.__setattr__(self, field.name, tuple(value))
        check_choice(self.sampler, "sampler", _SAMPLERS)
        check_choice(self.clamp, "clamp", CLAMP_POLICIES)
        check_choice(self.layout, "layout", _LAYOUTS)
        if self.device is not None:
            check_choice(self.device, "device", _DEVICES)
        for name in ("epochs", "batch_size", "num_depth"):
            value = getattr(self, name)
            if value < 1:
                raise ValueError(f"`{name}` must be >= 1, got {value}")
        if self.views < 2:
            raise ValueError(f"`views` must be >= 2 (a reference and a source view), got {self.views}")
        for name in ("train_size", "val_size", "val_every", "num_workers"):
            if getattr(self, name) < 0:
                raise ValueError(f"`{name}` must be >= 0, got {getattr(self, name)}")
        if self.max_steps is not None and self.max_steps < 1:
            raise ValueError(f"`max_steps` must be >= 1 (or None for no cap), got {self.max_steps}")
        if not self.lr > 0:
            raise ValueError(f"`lr` must be > 0, got {self.lr}")
        if not 0 < self.val_fraction < 1:
            raise ValueError(f"`val_fraction` must lie in (0, 1), got {self.val_fraction}")
        if self.resize is not None and (len(self.resize) != 2 or min(self.resize) < 1):
            raise ValueError(f"`resize` must be (H, W) with positive sizes, got {self.resize}")
        self.model_config()  # validates the model options (DDRNetConfig raises on bad ones)

    @property
    def synthetic(self) -> bool:
        """Whether the data is generated (``data == "synthetic"``)."""
        return self.data == "synthetic"

    @property
    def milestones(self) -> tuple[int, ...]:
        """The LR milestones of this run (see :func:`lr_milestones`)."""
        return lr_milestones(self.epochs)

    def model_config(self) -> DDRNetConfig:
        """The :class:`DDRNetConfig` these options describe."""
        changes: dict[str, Any] = {
            "sampler": self.sampler,
            "num_hypotheses": tuple(self.num_hypotheses),
            "interval_ratios": tuple(float(r) for r in self.interval_ratios),
            "clamp": self.clamp,
            "soft_temperature": self.soft_temperature,
            "rem_plain_last": self.rem_plain_last,
        }
        if self.depth_loss_weights is not None:
            changes["depth_loss_weights"] = tuple(self.depth_loss_weights)
        if self.refined_loss_weights is not None:
            changes["refined_loss_weights"] = tuple(self.refined_loss_weights)
        elif self.sampler != "learned":
            changes["refined_loss_weights"] = ()
        return DDRNetConfig(**changes)

    def to_dict(self) -> dict[str, Any]:
        """A plain dict (tuples as lists): JSON-serialisable and readable with ``weights_only=True``."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with ``changes`` applied (the config is frozen)."""
        return dataclasses.replace(self, **changes)


def _field_types() -> dict[str, Any]:
    return typing.get_type_hints(TrainConfig)


def _unwrap_optional(tp: Any) -> tuple[Any, bool]:
    origin = typing.get_origin(tp)
    union_types = (typing.Union,) + ((types.UnionType,) if hasattr(types, "UnionType") else ())
    if origin in union_types:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return args[0], True
    return tp, False


def _coerce(name: str, value: Any, tp: Any, source: str) -> Any:
    inner, optional = _unwrap_optional(tp)
    if value is None:
        if optional:
            return None
        raise ValueError(f"{source}: `{name}` must not be null")
    if typing.get_origin(inner) is tuple:
        (item_type, _ellipsis) = typing.get_args(inner)
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
            if item_type is str and isinstance(value, str):
                return (value,)
            raise ValueError(f"{source}: `{name}` must be a list, got {value!r}")
        return tuple(_coerce(f"{name}[{i}]", v, item_type, source) for i, v in enumerate(value))
    if inner is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{source}: `{name}` must be true or false, got {value!r}")
        return value
    if inner is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{source}: `{name}` must be an integer, got {value!r}")
        return value
    if inner is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{source}: `{name}` must be a number, got {value!r}")
        return float(value)
    if inner is str:
        if not isinstance(value, (str, os.PathLike)):
            raise ValueError(f"{source}: `{name}` must be a string, got {value!r}")
        return os.fspath(value)
    return value  # pragma: no cover - every field type is handled above


def config_from_mapping(values: Mapping[str, Any], source: str = "config") -> dict[str, Any]:
    """Check and coerce ``values`` (field names, ``-`` or ``_``) into :class:`TrainConfig` keyword arguments.

    Raises:
        ValueError: an unknown key (the valid ones are listed) or a value of the wrong type.
    """
    types_ = _field_types()
    out: dict[str, Any] = {}
    unknown = []
    for key, value in values.items():
        name = str(key).replace("-", "_")
        if name not in types_:
            unknown.append(key)
            continue
        out[name] = _coerce(name, value, types_[name], source)
    if unknown:
        raise ValueError(f"{source}: unknown key(s) {sorted(map(str, unknown))}; valid keys are {sorted(types_)}")
    return out


def load_config_file(path: Union[str, os.PathLike]) -> dict[str, Any]:
    """Read a JSON options file (one object of :class:`TrainConfig` fields) into checked keyword arguments.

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
    if not isinstance(values, dict):
        raise ValueError(f"config file {path} must hold one JSON object of options, got {type(values).__name__}")
    return config_from_mapping(values, f"config file {path}")
