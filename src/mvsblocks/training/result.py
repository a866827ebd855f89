"""What :func:`mvsblocks.training.train` returns (:class:`TrainResult`) and the progress-bar type it takes."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

from torch import nn

__all__ = ["Progress", "TrainResult"]

#: ``progress(iterable, **tqdm_kwargs)``, e.g. ``tqdm``
Progress = Callable[..., Any]


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` did (as seen by this process).

    Attributes:
        run_dir: the run folder, or ``None`` when nothing was written.
        epoch: 0-based index of the last epoch trained in (``-1`` if none ran).
        epoch_complete: whether that epoch ran to its end (False when ``max_steps`` stopped it).
        step: optimiser steps done in total (including those before a resume).
        losses: this process's training loss at every step of this invocation.
        metrics: the records of this invocation's validated epochs (``epoch_records`` with the validation
            metrics).
        checkpoint: the last checkpoint written (rank 0), or ``None``.
        model: the trained model (unwrapped from DistributedDataParallel), in train mode on its device.
        skipped_steps: non-finite steps skipped in total (``skip_nonfinite``; including before a resume).
        epoch_records: the record of every epoch of this invocation, validated or not (the lines of
            ``metrics.jsonl``): position, train loss, timings (``step_time_s``, ``data_wait_s``,
            ``data_wait_share``) and, after a validation, its metrics.
    """

    run_dir: Optional[Path]
    epoch: int
    epoch_complete: bool
    step: int
    losses: tuple[float, ...]
    metrics: tuple[dict[str, Any], ...]
    checkpoint: Optional[Path]
    model: nn.Module
    skipped_steps: int = 0
    epoch_records: tuple[dict[str, Any], ...] = ()
