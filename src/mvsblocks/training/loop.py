"""The training loop behind :func:`mvsblocks.training.train`: epochs of steps, validation, checkpoints.

:func:`~mvsblocks.training.state.build_state` does everything before the first step (in the RNG order
that keeps a resumed run bitwise the uninterrupted one); :class:`_Run` trains the remaining epochs, each
one ``train epoch → validate when due → checkpoint``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

import torch
from torch import nn

from mvsblocks.training import checkpoint as ckpt
from mvsblocks.training.config import TrainConfig
from mvsblocks.training.data import train_loader, val_loader
from mvsblocks.training.distributed import all_reduce_sum, barrier, broadcast_buffers, setup, teardown
from mvsblocks.training.run_folder import METRICS_FILE, append_metrics
from mvsblocks.training.state import TrainState, build_state
from mvsblocks.training.validation import check_ground_truth, move_batch, validate

__all__ = ["METRICS_FILE", "Progress", "TrainResult", "train"]

logger = logging.getLogger("mvsblocks.train")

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
        metrics: the validation records of this invocation (the lines of ``metrics.jsonl``).
        checkpoint: the last checkpoint written (rank 0), or ``None``.
        model: the trained model (unwrapped from DistributedDataParallel), in train mode on its device.
    """

    run_dir: Optional[Path]
    epoch: int
    epoch_complete: bool
    step: int
    losses: tuple[float, ...]
    metrics: tuple[dict[str, Any], ...]
    checkpoint: Optional[Path]
    model: nn.Module


def train(config: TrainConfig, progress: Optional[Progress] = None) -> TrainResult:
    """Train the model ``config`` describes (see ``docs/training.md``).

    Args:
        config: every option (a :class:`TrainConfig`).
        progress: ``progress(iterable, **tqdm_kwargs)`` wrapping each epoch's batches (e.g. ``tqdm``);
            ``None`` shows nothing. Only rank 0 uses it.

    Returns:
        A :class:`TrainResult`.

    Raises:
        FileExistsError: a non-empty run folder or an existing checkpoint without ``force``.
        FileNotFoundError: missing data folder or resume checkpoint.
        ValueError: inconsistent options (e.g. a resumed checkpoint of another model configuration).
    """
    ctx = setup(config.device)
    try:
        return _Run(build_state(config, ctx), progress).run()
    finally:
        teardown(ctx)


def _missing_gradients(model: nn.Module) -> list[str]:
    return [name for name, p in model.named_parameters() if p.requires_grad and p.grad is None]


def _wrap(progress: Progress, iterable: Any, **kwargs: Any) -> Any:
    """``progress(iterable, **kwargs)``, or ``progress(iterable)`` for wrappers that take no options."""
    try:
        return progress(iterable, **kwargs)
    except TypeError:
        return progress(iterable)


def _set_postfix(bar: Any, **values: Any) -> None:
    setter = getattr(bar, "set_postfix", None)
    if callable(setter):
        setter(**values)


class _Run:
    """The epochs of one invocation of :func:`train` over its :class:`TrainState`."""

    def __init__(self, state: TrainState, progress: Optional[Progress]) -> None:
        self.state, self.config, self.ctx, self.progress = state, state.config, state.ctx, progress
        self.epoch, self.complete, self.stopped = -1, True, False
        self.losses: list[float] = []
        self.records: list[dict[str, Any]] = []
        self.last_checkpoint: Optional[Path] = None
        self.checked_gradients = False

    def run(self) -> TrainResult:
        """Train the remaining epochs; return what was done."""
        self._train_epochs()
        s = self.state
        return TrainResult(
            s.run_dir, self.epoch, self.complete, s.step, tuple(self.losses), tuple(self.records),
            self.last_checkpoint, s.model,
        )  # fmt: skip

    # ---------------------------------------------------------------------------------------- epochs

    def _train_epochs(self) -> None:
        config, state = self.config, self.state
        start = state.start_epoch
        self.epoch, self.complete = (start, False) if state.skip else (start - 1, True)
        self.stopped = config.max_steps is not None and state.step >= config.max_steps
        if self.ctx.is_main and (self.stopped or start >= config.epochs):
            logger.info("nothing to train: the run is at epoch %d of %d, step %d", start, config.epochs, state.step)
        for epoch in range(start, start if self.stopped else config.epochs):
            self.epoch = epoch
            done, record = self._train_epoch(epoch)
            self._validate(epoch, record)
            self._save_checkpoint(epoch, done)
            barrier(self.ctx)
            if self.stopped:
                break

    def _train_epoch(self, epoch: int) -> tuple[int, dict[str, Any]]:
        """One epoch (the rest of it, when resumed inside it); returns its steps done and its record."""
        config, state = self.config, self.state
        started = time.perf_counter()
        done = state.skip if epoch == state.start_epoch else 0
        loader = train_loader(state.train_set, state.sampler, config, self.ctx, epoch, done)
        batches: Any = loader
        if self.ctx.is_main and self.progress is not None:
            desc, total = f"epoch {epoch + 1}/{config.epochs}", state.per_epoch - done
            batches = _wrap(self.progress, loader, desc=desc, total=total)
        state.network.train()
        loss_sum, loss_count = 0.0, 0
        for batch in batches:
            value = self._train_step(batch)
            done += 1
            loss_sum, loss_count = loss_sum + value, loss_count + 1
            _set_postfix(batches, loss=f"{loss_sum / loss_count:.4g}")
            if config.max_steps is not None and state.step >= config.max_steps:
                self.stopped = True
                break
        self.complete = done >= state.per_epoch
        epoch_lr = state.optimizer.param_groups[0]["lr"]
        if self.complete:
            state.scheduler.step()
        return done, self._epoch_record(epoch, epoch_lr, loss_sum, loss_count, started)

    def _train_step(self, batch: Mapping[str, Any]) -> float:
        """One optimiser step; returns the loss."""
        check_ground_truth(batch)
        batch = move_batch(batch, self.ctx.device)
        out = self.state.network(batch["imgs"], batch["proj_matrices"], batch["depth_values"])
        loss, _ = self.state.loss_fn(out, batch["depth"], batch["mask"])
        self.state.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if not self.checked_gradients:
            self.checked_gradients = True
            self._check_gradients()
        self.state.optimizer.step()
        self.state.step += 1
        value = float(loss.detach())
        self.losses.append(value)
        return value

    def _check_gradients(self) -> None:
        missing = _missing_gradients(self.state.model)
        if missing:
            message = f"parameters without a gradient after the first step: {missing[:10]}"
            if self.ctx.distributed:
                raise RuntimeError(message + " (DistributedDataParallel needs every parameter in the loss)")
            logger.warning(message)

    def _epoch_record(self, epoch: int, lr: float, loss_sum: float, count: int, started: float) -> dict[str, Any]:
        totals = all_reduce_sum(torch.tensor([loss_sum, float(count)], dtype=torch.float64), self.ctx)
        train_loss = float(totals[0] / totals[1]) if totals[1] > 0 else None
        record: dict[str, Any] = {
            "epoch": epoch,
            "step": self.state.step,
            "epoch_complete": self.complete,
            "lr": lr,
            "train_loss": train_loss,
            "time_s": round(time.perf_counter() - started, 3),
        }
        if self.ctx.is_main:
            loss_text = f"{train_loss:.4f}" if train_loss is not None else "n/a"
            logger.info(
                "epoch %d/%d: step %d, train loss %s, lr %.3g, %.1f s",
                *(epoch + 1, self.config.epochs, record["step"], loss_text, lr, record["time_s"]),
            )
        return record

    # ---------------------------------------------------------------------------------------- validation, checkpoint

    def _validate(self, epoch: int, record: dict[str, Any]) -> None:
        """Validate when due (every ``val_every`` complete epochs, after the last, when stopped)."""
        config, ctx, state = self.config, self.ctx, self.state
        last = epoch + 1 == config.epochs
        every = self.complete and ((epoch + 1) % max(config.val_every, 1) == 0 or last)
        if config.val_every <= 0 or not (every or self.stopped) or len(state.val_set) == 0:  # type: ignore[arg-type]
            return
        broadcast_buffers(state.model, ctx)
        record.update(validate(state.model, state.loss_fn, val_loader(state.val_set, config, ctx), ctx))
        self.records.append(record)
        if not ctx.is_main:
            return
        logger.info(
            "validation after epoch %d: MAE %.3f, within 1/2/4 intervals %.3f/%.3f/%.3f, stage-1 coverage %s",
            epoch + 1,
            record["mae"] if record["mae"] is not None else float("nan"),
            *(record[f"within_{t}"] or 0.0 for t in (1, 2, 4)),
            record.get("stage1_coverage"),
        )
        if state.run_dir is not None:
            append_metrics(state.run_dir, record)

    def _save_checkpoint(self, epoch: int, done: int) -> None:
        """Rank 0 writes the checkpoint of this position (atomically)."""
        state = self.state
        if not self.ctx.is_main or state.run_dir is None:
            return
        position = (epoch, self.complete, done, state.step)
        payload = ckpt.checkpoint_payload(state.model, state.optimizer, state.scheduler, self.config, position)
        path = state.run_dir / ckpt.checkpoint_name(epoch, self.complete, state.step)
        self.last_checkpoint = ckpt.atomic_save(payload, path, force=self.config.force)
