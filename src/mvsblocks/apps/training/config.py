"""The frozen :class:`TrainConfig` of ``mvsblocks train`` and the LR schedule.

:class:`TrainConfig` holds the model's :class:`~mvsblocks.models.DDRNetConfig` in its ``model`` field and
the run, data and optimisation options beside it. Every field is a :func:`mvsblocks.settings.setting`, so
the command-line flags (:mod:`mvsblocks.apps.training.options`), the options table of ``docs/training.md`` and
the JSON form (``settings.to_plain`` / ``settings.from_plain``, nested: ``{"model": {...}, "out": ...}``)
all come from the declarations below.

Example:
    >>> from mvsblocks.models import DDRNetConfig
    >>> config = TrainConfig(model=DDRNetConfig(num_hypotheses=(16, 8, 8)), epochs=8)
    >>> config.model.num_hypotheses, config.milestones
    ((16, 8, 8), (5, 6, 7))
    >>> config.replace(height=64).height
    64
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Optional

from mvsblocks.models.config import DDRNetConfig
from mvsblocks.nn.kernels import KERNEL_MODES
from mvsblocks.settings import documented, field_choices, setting, to_plain
from mvsblocks.synthetic.realism import SCENE_PRESETS
from mvsblocks.validation import check_choice, check_positive_int
from mvsblocks.validation.options import check_number, check_size_multiple, check_size_multiples

__all__ = ["GROUPS", "LOSS_UNITS", "PAPER_MILESTONE_FRACTIONS", "RUN_LOCAL_KEYS", "TrainConfig", "lr_milestones"]

#: The paper halves the learning rate at epochs 10, 12 and 14 of 16.
PAPER_MILESTONE_FRACTIONS = (10 / 16, 12 / 16, 14 / 16)

#: Options that belong to one invocation and are never inherited from a checkpoint on resume.
RUN_LOCAL_KEYS = frozenset({"resume", "force", "max_steps", "device", "num_workers", "cache_mib", "kernels", "out"})

#: The units ``TrainConfig.loss_units`` takes.
LOSS_UNITS = ("depth", "pixels", "percent")


#: The least value of each integer option (views: a reference and a source view; num_depth: an interval).
_MINIMA = {"epochs": 1, "batch_size": 1, "train_size": 1, "val_size": 0, "views": 2, "num_depth": 2}
_MINIMA |= {"val_every": 0, "cache_mib": 0}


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


_MODEL_HELP = (
    "DDRNetConfig fields. A --sampler given without --refined-loss-weights gets that sampler's β: none for "
    "the baselines fixed and variance (CasMVSNet's loss), (3, 0) for learned."
)
#: the settings of each group of the ``mvsblocks train`` flags (and of the docs' options tables)
GROUPS = ("run", "data", "optimisation")
_run, _data, _optimisation = (functools.partial(setting, group=group) for group in GROUPS)


@documented
@dataclass(frozen=True)
class TrainConfig:
    """Every option of ``mvsblocks train``: the model's settings and those of the run, data and optimiser.

    The flag of field ``a_b`` is ``--a-b`` (``num_workers``: ``--workers``); the model's fields are flags
    too (``--num-hypotheses``).
    """

    # a frozen instance, shared safely (setting() gives it a default_factory)
    model: DDRNetConfig = setting(DDRNetConfig(), _MODEL_HELP)  # noqa: RUF009
    # run
    out: Optional[str] = _run(
        None,
        "Run folder (checkpoints, metrics.jsonl, config.json); unset writes nothing (programmatic use; "
        "the command needs it, or a resumed checkpoint whose folder is used).",
    )
    resume: Optional[str] = _run(None, "A checkpoint file, or a run folder (its latest checkpoint), to resume.")
    init_weights: Optional[str] = _run(
        None,
        "Start a new run from these model weights (not their optimiser or step): the name of shipped weights "
        "(e.g. synthetic-v1) or a checkpoint file; their architecture must be the run's model. A resumed run "
        "keeps its checkpoint's weights.",
    )
    force: bool = _run(False, "Overwrite existing checkpoints and accept a non-empty run folder.")
    # data
    data: str = _data("synthetic", "`synthetic` (generated scenes) or a dataset folder.")
    layout: str = _data("eval", "Layout of a dataset folder.", choices=("eval", "dtu_train"))
    scans: Optional[tuple[str, ...]] = _data(
        None, "Training scans (names, or one list file); unset: every scan minus the validation ones."
    )
    val_scans: Optional[tuple[str, ...]] = _data(
        None, "Validation scans (names, or one list file); unset: the last ones, a share of val_fraction."
    )
    val_fraction: float = _data(0.1, "Share of the scans (of one scan: its samples) held out for validation.")
    interval_scale: float = _data(1.06, "Multiplies the cams' depth interval (CasMVSNet's DTU setting: 1.06).")
    resize: Optional[tuple[int, ...]] = _data(
        None, "H W every folder image is resized to (unset: native size).", nargs=2, metavar=("H", "W")
    )
    train_size: int = _data(64, "Synthetic training items.")
    val_size: int = _data(8, "Synthetic validation items (drawn with seed data_seed + 1).")
    data_seed: int = _data(0, "Seed of the synthetic training scenes.")
    height: int = _data(128, "Synthetic image height (a multiple of 32).")
    width: int = _data(160, "Synthetic image width (a multiple of 32).")
    views: int = _data(3, "V, the reference plus the source views.")
    num_depth: int = _data(192, "D0, the planes of depth_values.")
    scenes: str = _data(
        "classic",
        "Synthetic scene generator: classic (noise textures, DTU-like rig), realistic (natural textures, hard "
        "regions, photometric changes, varied rigs; see docs/training-history.md), realistic-wide (also smaller "
        "baselines and farther backgrounds), realistic-full (also arcs up to 40°), realistic-broad (also "
        "baselines up to 50 % and more, stronger highlights) or realistic-hard (realistic-broad for 40 % of the "
        "scenes, its wide, far and glossy ends for 20 % each) or realistic-hard-wide (the same parts drawn "
        "30/40/15/15 %: twice as many wide baselines); "
        "mvsblocks.synthetic.SCENE_PRESETS.",
        choices=("classic", *SCENE_PRESETS),
    )
    mixed_shapes: bool = _data(
        False,
        "Realistic scenes: each item draws its view count (2..views) and size (up to height×width); needs batch "
        "size 1.",
    )
    # optimisation
    epochs: int = _optimisation(16, "Epochs to train.")
    batch_size: int = _optimisation(2, "Items per step and per process.")
    lr: float = _optimisation(1e-3, "Adam's learning rate, halved at the paper's milestones scaled to the epochs.")
    loss_units: str = _optimisation(
        "depth",
        "Unit of the depth errors in the loss: depth (scene units, CasMVSNet's loss) or pixels (each error over "
        "the depth change of one pixel of reprojection in the source view where depth moves it fastest, at the "
        "stage's resolution; the unit of the panel's bad-pixel rates, so that scenes of every scale and "
        "baseline weigh alike; see mvsblocks.metrics.tolerance_ms) or percent (each error over 1 % of the true "
        "depth: scale-free, but blind to the baseline).",
        choices=LOSS_UNITS,
    )
    max_steps: Optional[int] = _optimisation(None, "Stop after this many optimiser steps in total (unset: no cap).")
    seed: int = _optimisation(0, "Seeds Python, NumPy, torch, the DataLoader generator and its workers.")
    val_every: int = _optimisation(1, "Validate every this many epochs (and after the last); 0 disables validation.")
    num_workers: Optional[int] = _optimisation(
        None,
        "DataLoader workers (unset: 1 for synthetic data, 0 for folders); an epoch whose items are all "
        "cached loads in the main process.",
        flag="--workers",
    )
    cache_mib: int = _optimisation(
        1024,
        "MiB of rendered synthetic items kept in memory across epochs (training and validation); 0 renders "
        "every item every epoch.",
    )
    device: Optional[str] = _run(None, "Training device (unset: CUDA when available).", choices=("cpu", "cuda"))
    kernels: str = _optimisation(
        "fast",
        "Convolution kernels: fast (oneDNN in channels-last on the CPU) or plain (PyTorch's defaults, what the "
        "official code runs); see mvsblocks.nn.kernels.",
        choices=KERNEL_MODES,
    )
    sync_bn: bool = _optimisation(False, "Convert BatchNorm to SyncBatchNorm (distributed CUDA runs).")
    skip_nonfinite: bool = _optimisation(
        False, "Skip (count and log) a step whose loss or gradients are not finite instead of stopping the run."
    )

    def __post_init__(self) -> None:
        if not isinstance(self.model, DDRNetConfig):
            raise TypeError(f"`model` must be a DDRNetConfig, got {type(self.model).__name__}")
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, list):
                object.__setattr__(self, field.name, value := tuple(value))
            choices = field_choices(field)
            if choices is not None and value is not None:
                check_choice(value, field.name, choices)
        self._check_ranges()
        self._check_scenes()

    def _check_scenes(self) -> None:
        if self.scenes != "classic" and not self.synthetic:
            raise ValueError(
                f"`scenes` {self.scenes} generates synthetic data: it needs `data` synthetic, got {self.data!r}"
            )
        if self.mixed_shapes and self.scenes not in SCENE_PRESETS:
            raise ValueError(f"`mixed_shapes` needs `scenes` one of {tuple(SCENE_PRESETS)}, got `scenes` {self.scenes}")
        if self.mixed_shapes and self.batch_size != 1:
            raise ValueError(
                "`mixed_shapes` needs `batch_size` 1 (items of different shapes cannot be batched), "
                f"got {self.batch_size}"
            )
        if self.init_weights is not None and not (isinstance(self.init_weights, str) and self.init_weights):
            raise ValueError(f"`init_weights` must be the name of shipped weights or a file, got {self.init_weights!r}")

    def _check_ranges(self) -> None:
        for name, minimum in _MINIMA.items():
            check_positive_int(getattr(self, name), name, minimum)
        if self.max_steps is not None:
            check_positive_int(self.max_steps, "max_steps", 1)
        if self.num_workers is not None:
            check_positive_int(self.num_workers, "num_workers", 0)
        check_number(self.lr, "lr", low=0)
        check_number(self.val_fraction, "val_fraction", low=0, high=1)
        check_number(self.interval_scale, "interval_scale", low=0)
        if not self.data:
            raise ValueError("`data` must be `synthetic` or a dataset folder, got an empty string")
        multiple = self.model.size_multiple
        check_size_multiples({"height": self.height, "width": self.width}, multiple)
        if self.resize is not None:
            if len(self.resize) != 2:
                raise ValueError(f"`resize` must be two sizes, H W, got {self.resize}")
            for part, size in zip((" H", " W"), self.resize):
                check_size_multiple(size, "resize", multiple, part)

    @property
    def synthetic(self) -> bool:
        """Whether the data is generated (``data == "synthetic"``)."""
        return self.data == "synthetic"

    @property
    def milestones(self) -> tuple[int, ...]:
        """The LR milestones of this run (see :func:`lr_milestones`)."""
        return lr_milestones(self.epochs)

    def to_dict(self) -> dict[str, Any]:
        """``settings.to_plain(self)``: nested (``{"model": {...}, "out": ...}``), JSON- and ``weights_only``-safe."""
        return to_plain(self)

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with ``changes`` applied (the config is frozen); the model's: ``model=config.model.replace(...)``."""
        return dataclasses.replace(self, **changes)
