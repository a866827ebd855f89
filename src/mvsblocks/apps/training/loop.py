"""The training loop behind :func:`mvsblocks.apps.training.train`: epochs of steps, validation, checkpoints.

:func:`~mvsblocks.apps.training.state.build_state` does everything before the first step (in the RNG order
that keeps a resumed run bitwise the uninterrupted one); :class:`_Run` trains the remaining epochs, each
one ``train epoch → validate when due → its line in metrics.jsonl → checkpoint``; each step's wait for its
batch is timed (:class:`~mvsblocks.apps.training.data.StepClock`) for the epoch's record. A step whose loss,
gradients or buffers are not finite (:class:`~mvsblocks.apps.training.guard.StepGuard`, agreed over the
ranks) is undone; it is then skipped and counted (``skip_nonfinite``) or it stops the run with a
:class:`NonFiniteError` naming the step, after the last good state is saved as a mid-epoch checkpoint.
"""

from __future__ import annotations

import logging
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, NoReturn, Optional

import torch
from torch import nn

from mvsblocks.apps.training import checkpoint as ckpt
from mvsblocks.apps.training.config import TrainConfig
from mvsblocks.apps.training.data import StepClock, train_loader, val_loader
from mvsblocks.apps.training.distributed import all_reduce_sum, barrier, broadcast_buffers, setup, teardown
from mvsblocks.apps.training.guard import NonFiniteError, StepGuard
from mvsblocks.apps.training.resumed import recorded_config
from mvsblocks.apps.training.run_folder import METRICS_FILE, append_metrics
from mvsblocks.apps.training.state import TrainState, build_state
from mvsblocks.apps.training.validation import batch_loss, check_ground_truth, move_batch, validate

__all__ = ["METRICS_FILE", "NonFiniteError", "Progress", "TrainResult", "train"]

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
        FileNotFoundError: missing data folder, resume checkpoint or ``init_weights``.
        ValueError: inconsistent options (e.g. a resumed checkpoint of another model configuration, or
            ``init_weights`` of another architecture), or a corrupted checkpoint to resume or start from.
        NonFiniteError: a non-finite loss or gradient (without ``skip_nonfinite``) or weight; the message
            names the step and the checkpoint that holds the last good state.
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


def _or_nan(value: Optional[float]) -> float:
    return float("nan") if value is None else value


def _set_postfix(bar: Any, **values: Any) -> None:
    setter = getattr(bar, "set_postfix", None)
    if callable(setter):
        setter(**values)


class _Run:
    """The epochs of one invocation of :func:`train` over its :class:`TrainState`."""

    def __init__(self, state: TrainState, progress: Optional[Progress]) -> None:
        self.state, self.config, self.ctx, self.progress = state, state.config, state.ctx, progress
        self.guard = StepGuard(state.model, state.ctx)
        self.epoch, self.done, self.complete, self.stopped = -1, 0, True, False
        self.losses: list[float] = []
        self.records: list[dict[str, Any]] = []  # validated epochs
        self.epoch_records: list[dict[str, Any]] = []  # every epoch (the lines of metrics.jsonl)
        self.last_checkpoint: Optional[Path] = None
        self.checked_gradients = False
        self.loss_sum, self.loss_count, self.epoch_skipped = 0.0, 0, 0
        self.totals: dict[str, Any] = {}

    def run(self) -> TrainResult:
        """Train the remaining epochs; return what was done."""
        self._train_epochs()
        s = self.state
        return TrainResult(
            s.run_dir, self.epoch, self.complete, s.step, tuple(self.losses), tuple(self.records),
            self.last_checkpoint, s.model, s.skipped, tuple(self.epoch_records),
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
            record = self._train_epoch(epoch)
            self._validate(epoch, record)
            self._write_record(record)
            self._save_checkpoint()
            barrier(self.ctx)
            if self.stopped:
                break

    def _train_epoch(self, epoch: int) -> dict[str, Any]:
        """One epoch (the rest of it, when resumed inside it); returns its record."""
        config, state = self.config, self.state
        started = time.perf_counter()
        carried = state.carried if epoch == state.start_epoch else {}
        self.done = state.skip if epoch == state.start_epoch else 0
        self.loss_sum, self.loss_count = carried.get("loss_sum", 0.0), carried.get("loss_count", 0)
        self.epoch_skipped = carried.get("skipped_steps", 0)
        loader = train_loader(state.train_set, state.sampler, config, self.ctx, epoch, self.done)
        batches: Any = loader
        if self.ctx.is_main and self.progress is not None:
            desc, total = f"epoch {epoch + 1}/{config.epochs}", state.per_epoch - self.done
            batches = _wrap(self.progress, loader, desc=desc, total=total)
        state.network.train()
        clock = StepClock()
        for batch in clock.batches(batches, self._prepare):
            try:
                value = self._train_step(batch)
            except NonFiniteError as error:
                self._stop(error)
            clock.step_done()
            self.done += 1
            if value is not None:
                self.loss_sum, self.loss_count = self.loss_sum + value, self.loss_count + 1
                _set_postfix(batches, loss=f"{self.loss_sum / self.loss_count:.4g}")
            if config.max_steps is not None and state.step >= config.max_steps:
                self.stopped = True
                break
        self.complete = self.done >= state.per_epoch
        epoch_lr = state.optimizer.param_groups[0]["lr"]
        if self.complete:
            with warnings.catch_warnings():  # every step skipped (non-finite): the epoch schedule still advances
                warnings.filterwarnings("ignore", message=r"Detected call of `lr_scheduler\.step\(\)` before")
                state.scheduler.step()
        return self._epoch_record(epoch, epoch_lr, started, clock)

    def _prepare(self, batch: Mapping[str, Any]) -> dict[str, Any]:
        """A loaded batch checked and on the device (timed as a part of the step's data wait)."""
        check_ground_truth(batch)
        return move_batch(batch, self.ctx.device)

    def _train_step(self, batch: Mapping[str, Any]) -> Optional[float]:
        """One optimiser step on a prepared batch; returns the loss (``None``: a non-finite step, skipped)."""
        state = self.state
        self.guard.snapshot()
        out = state.network(batch["imgs"], batch["proj_matrices"], batch["depth_values"])
        loss = batch_loss(state.loss_fn, out, batch, self.config.loss_units)
        state.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if not self.checked_gradients:
            self.checked_gradients = True
            self._check_gradients()
        problem = self.guard.step_problem(loss)
        if problem is not None:
            self.guard.undo()
            return self._skip(problem)
        state.optimizer.step()
        state.step += 1
        problem = self.guard.weights_problem()
        if problem is not None:
            raise NonFiniteError(f"non-finite {problem} after the optimiser step {self._where(-1)}")
        value = float(loss.detach())
        self.losses.append(value)
        return value

    def _where(self, offset: int = 0) -> str:
        """Where the run stands: the step about to be taken (``offset=-1``: the one just taken)."""
        return (
            f"at step {self.state.step + 1 + offset} (epoch {self.epoch + 1}/{self.config.epochs}, "
            f"batch {self.done + 1} of {self.state.per_epoch})"
        )

    def _skip(self, problem: str) -> None:
        """Count and log a skipped step, or raise (recoverable: the step was undone) without skip_nonfinite."""
        if not self.config.skip_nonfinite:
            raise NonFiniteError(f"non-finite {problem} {self._where()}", recoverable=True)
        self.state.skipped += 1
        self.epoch_skipped += 1
        if self.ctx.is_main:
            logger.warning("non-finite %s %s: step skipped (%d so far)", problem, self._where(), self.state.skipped)

    def _stop(self, error: NonFiniteError) -> NoReturn:
        """Save the last good state (when the step was undone and the weights are finite), then raise."""
        self.complete = False
        self._reduce()
        note = f"; the last checkpoint is {self.last_checkpoint}" if self.last_checkpoint else ""
        if error.recoverable and self.state.run_dir is not None and self.guard.weights_problem() is None:
            path = self._save_checkpoint(keep_existing=True)
            barrier(self.ctx)
            note = f"; the last good state is {path}: resume it with `skip_nonfinite` on (--skip-nonfinite) to skip"
            note += " such steps, or fix the data"
        raise NonFiniteError(f"training stopped: {error}{note}", error.recoverable) from None

    def _check_gradients(self) -> None:
        missing = _missing_gradients(self.state.model)
        if missing:
            message = f"parameters without a gradient after the first step: {missing[:10]}"
            if self.ctx.distributed:
                raise RuntimeError(message + " (DistributedDataParallel needs every parameter in the loss)")
            logger.warning(message)

    def _reduce(self, extra: Sequence[float] = ()) -> list[float]:
        """Set ``totals`` (the epoch's loss sum and count over every rank, its skipped steps); ``extra`` summed too."""
        values = torch.tensor([self.loss_sum, float(self.loss_count), *extra], dtype=torch.float64)
        sums = all_reduce_sum(values, self.ctx).tolist()
        self.totals = {"loss_sum": sums[0], "loss_count": int(sums[1]), "skipped_steps": self.epoch_skipped}
        return sums[2:]

    def _epoch_record(self, epoch: int, lr: float, started: float, clock: StepClock) -> dict[str, Any]:
        timings = StepClock.fields(self._reduce(clock.sums()), self.ctx.world_size)
        count = self.totals["loss_count"]
        train_loss = self.totals["loss_sum"] / count if count > 0 else None
        record: dict[str, Any] = {
            "epoch": epoch,
            "step": self.state.step,
            "epoch_complete": self.complete,
            "lr": lr,
            "train_loss": train_loss,
            "skipped_steps": self.epoch_skipped,
            "time_s": round(time.perf_counter() - started, 3),
            **timings,
        }
        if self.ctx.is_main:
            loss_text = f"{train_loss:.4f}" if train_loss is not None else "n/a"
            per_step, share = (_or_nan(timings[k]) for k in ("step_time_s", "data_wait_share"))
            logger.info(
                "epoch %d/%d: step %d, train loss %s, lr %.3g, %.1f s, %.3f s/step, data wait %.1f %%",
                *(epoch + 1, self.config.epochs, record["step"], loss_text, lr, record["time_s"]),
                *(per_step, 100 * share),
            )
        return record

    def _write_record(self, record: dict[str, Any]) -> None:
        """Keep the epoch's record; rank 0 appends it to ``metrics.jsonl`` (validated or not)."""
        self.epoch_records.append(record)
        if self.ctx.is_main and self.state.run_dir is not None:
            append_metrics(self.state.run_dir, record)

    # ---------------------------------------------------------------------------------------- validation, checkpoint

    def _validate(self, epoch: int, record: dict[str, Any]) -> None:
        """Validate when due (every ``val_every`` complete epochs, after the last, when stopped)."""
        config, ctx, state = self.config, self.ctx, self.state
        last = epoch + 1 == config.epochs
        every = self.complete and ((epoch + 1) % max(config.val_every, 1) == 0 or last)
        if config.val_every <= 0 or not (every or self.stopped) or len(state.val_set) == 0:  # type: ignore[arg-type]
            return
        broadcast_buffers(state.model, ctx)
        record.update(
            validate(state.model, state.loss_fn, val_loader(state.val_set, config, ctx), ctx, config.loss_units)
        )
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

    def _save_checkpoint(self, keep_existing: bool = False) -> Optional[Path]:
        """Rank 0 writes the checkpoint of this position (atomically); returns its path (every rank)."""
        state = self.state
        if state.run_dir is None:
            return None
        path = state.run_dir / ckpt.checkpoint_name(self.epoch, self.complete, state.step)
        if not self.ctx.is_main or (keep_existing and path.is_file() and not self.config.force):
            return path
        position = (self.epoch, self.complete, self.done, state.step)
        extra = {"epoch_totals": self.totals, "skipped_steps": state.skipped}
        recorded = recorded_config(self.config, state.run_dir)
        payload = ckpt.checkpoint_payload(state.model, state.optimizer, state.scheduler, recorded, position, extra)
        self.last_checkpoint = ckpt.atomic_save(payload, path, force=self.config.force)
        return path
