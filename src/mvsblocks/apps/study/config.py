"""The options of ``mvsblocks study`` (:class:`StudyConfig`): variants, seeds, budget, scenes, output.

Every field is a :func:`mvsblocks.settings.setting`, so the command-line flags and the options table of
``docs/study.md`` derive from the declarations below.

Example:
    >>> config = StudyConfig(out="study", steps=40)
    >>> config.train_size, config.variants[:2]
    (40, ('fixed', 'variance'))
    >>> StudyConfig(out="study", steps=5, epochs=2)
    Traceback (most recent call last):
    ...
    ValueError: `steps` (5) must be a multiple of `epochs` (2)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Optional

from mvsblocks.apps.study.variants import VARIANTS
from mvsblocks.settings import documented, setting
from mvsblocks.synthetic import TEXTURE_SOURCES
from mvsblocks.synthetic.realism import SCENE_PRESETS
from mvsblocks.validation import check_choice, check_positive_int
from mvsblocks.validation.options import check_number, check_size_multiples

__all__ = ["RUN_LOCAL", "StudyConfig"]

#: Fields that may change between invocations of one study folder (everything else must match to resume).
RUN_LOCAL = frozenset({"out", "force", "device", "timing_repeats", "variants", "seeds"})


@documented
@dataclass(frozen=True)
class StudyConfig:
    """What ``mvsblocks study`` trains and evaluates, at which size, and where the results go."""

    out: Optional[str] = setting(None, "The study folder: runs/, study.json and figures/ (resumed when it exists).")
    force: bool = setting(False, "Replace an existing study.json and figures (the runs are kept and reused).")
    variants: tuple[str, ...] = setting(tuple(VARIANTS), "Range variants to compare.", choices=tuple(VARIANTS))
    seeds: tuple[int, ...] = setting((0, 1, 2), "Training seeds; every variant trains once per seed.")
    steps: int = setting(500, "Optimiser steps per run (equal for every variant): epochs × train_size / batch_size.")
    epochs: int = setting(2, "Epochs per run (the paper's LR milestones are scaled to them).")
    batch_size: int = setting(2, "Items per step.")
    lr: float = setting(1e-3, "Adam's learning rate.")
    init: str = setting(
        "synthetic-v1",
        "Backbone every run starts from: shipped weights or a checkpoint (feature net and 3D U-Nets only; REM "
        "starts afresh from the run's seed), or `none` for a random initialisation.",
    )
    data: str = setting("synthetic", "`synthetic` (generated scenes) or a DTU-format dataset folder.")
    layout: str = setting("dtu_train", "Layout of a dataset folder.", choices=("eval", "dtu_train"))
    scenes: str = setting("realistic", "Synthetic training scenes.", choices=("classic", *SCENE_PRESETS))
    data_seed: int = setting(0, "Seed of the synthetic training scenes (the same for every run).")
    height: int = setting(96, "Training image height (a multiple of 32).")
    width: int = setting(128, "Training image width (a multiple of 32).")
    views: int = setting(3, "V, the reference plus the source views, in training and evaluation.")
    num_depth: int = setting(128, "D0, the planes of the initial depth range.")
    eval_scenes: int = setting(12, "Held-out scenes (or a folder's validation items) to evaluate on.")
    eval_seed: int = setting(5000, "Seed of the held-out synthetic evaluation scenes.")
    eval_split: str = setting("heldout", "Texture sources of the evaluation scenes.", choices=tuple(TEXTURE_SOURCES))
    eval_height: int = setting(128, "Evaluation image height (a multiple of 32).")
    eval_width: int = setting(160, "Evaluation image width (a multiple of 32).")
    max_distance: float = setting(50.0, "Point distances above this (scene units) are left out of the cloud metrics.")
    timing_repeats: int = setting(5, "Forward passes per variant for the median inference time.")
    device: Optional[str] = setting(
        None, "Torch device (default: cuda if available, else cpu).", choices=("cpu", "cuda")
    )

    def __post_init__(self) -> None:
        for name in ("variants", "seeds"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if not self.variants:
            raise ValueError("`variants` must name at least one variant")
        for name in self.variants:
            check_choice(name, "variants", tuple(VARIANTS))
        if len(set(self.variants)) != len(self.variants) or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"`variants` and `seeds` must not repeat, got {self.variants} and {self.seeds}")
        if not self.seeds or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in self.seeds):
            raise ValueError(f"`seeds` must be one or more integers >= 0, got {self.seeds!r}")
        for name in ("steps", "epochs", "batch_size", "eval_scenes", "timing_repeats"):
            check_positive_int(getattr(self, name), name)
        check_positive_int(self.views, "views", 2)
        check_positive_int(self.num_depth, "num_depth", 2)
        check_number(self.lr, "lr", low=0)
        check_number(self.max_distance, "max_distance", low=0)
        if self.steps % self.epochs:
            raise ValueError(f"`steps` ({self.steps}) must be a multiple of `epochs` ({self.epochs})")
        check_size_multiples(
            {name: getattr(self, name) for name in ("height", "width", "eval_height", "eval_width")}, 32
        )
        for name in ("init", "data"):
            if not (isinstance(getattr(self, name), str) and getattr(self, name)):
                raise ValueError(f"`{name}` must be a non-empty string, got {getattr(self, name)!r}")
        check_choice(self.layout, "layout", ("eval", "dtu_train"))
        check_choice(self.scenes, "scenes", ("classic", *SCENE_PRESETS))
        check_choice(self.eval_split, "eval_split", tuple(TEXTURE_SOURCES))

    def replace(self, **changes: Any) -> StudyConfig:
        """A copy with ``changes`` applied (the config is frozen)."""
        return dataclasses.replace(self, **changes)

    @property
    def synthetic(self) -> bool:
        """Whether the runs train and evaluate on generated scenes."""
        return self.data == "synthetic"

    @property
    def train_size(self) -> int:
        """Training items per epoch: ``steps × batch_size / epochs``."""
        return self.steps * self.batch_size // self.epochs
