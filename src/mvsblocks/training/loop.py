"""The training loop behind :func:`mvsblocks.train.train`."""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import random
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np
import torch
from torch import nn
from torch.nn.parallel import DistributedDataParallel

from mvsblocks.models import DDRNet
from mvsblocks.training import checkpoint as ckpt
from mvsblocks.training.config import TrainConfig
from mvsblocks.training.data import build_datasets, steps_per_epoch, train_loader, train_sampler, val_loader
from mvsblocks.training.distributed import (
    DistContext,
    all_reduce_sum,
    barrier,
    broadcast_buffers,
    setup,
    teardown,
)
from mvsblocks.training.validation import check_ground_truth, move_batch, validate

__all__ = ["METRICS_FILE", "TrainResult", "train"]

logger = logging.getLogger("mvsblocks.train")

METRICS_FILE = "metrics.jsonl"
CONFIG_FILE = "config.json"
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


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def _config_differences(stored: Any, current: Any) -> list[str]:
    return [
        f"{f.name}: checkpoint {getattr(stored, f.name)!r} vs now {getattr(current, f.name)!r}"
        for f in dataclasses.fields(current)
        if getattr(stored, f.name) != getattr(current, f.name)
    ]


def _check_run_folder(config: TrainConfig, run_dir: Optional[Path], resume: Optional[Mapping[str, Any]]) -> None:
    if run_dir is None or config.force:
        return
    if resume is None:
        if run_dir.exists() and (not run_dir.is_dir() or any(run_dir.iterdir())):
            raise FileExistsError(
                f"run folder {run_dir} is not empty; pass --force to reuse it or --resume to continue its run"
            )
        return
    key = ckpt.position_key(resume["epoch"], resume.get("epoch_complete", True), resume["step"])
    pending = ckpt.pending_checkpoints(run_dir, key)
    if pending:
        raise FileExistsError(
            f"checkpoint {pending[0]} is newer than the one resumed ({resume['path']}) and would be overwritten; "
            "pass --force to overwrite it, or resume from the newest checkpoint"
        )


def _missing_gradients(model: nn.Module) -> list[str]:
    return [name for name, p in model.named_parameters() if p.requires_grad and p.grad is None]


def _append_jsonl(path: Path, record: Mapping[str, Any]) -> None:
    with open(path, "a", encoding="utf-8") as handle:
        handle.write(json.dumps(record, allow_nan=False) + "\n")
        handle.flush()
        os.fsync(handle.fileno())


def _payload(
    model: nn.Module, optimizer, scheduler, config: TrainConfig, epoch: int, complete: bool, batch: int, step: int
) -> dict[str, Any]:
    return {
        "format": ckpt.CHECKPOINT_FORMAT,
        "epoch": epoch,
        "epoch_complete": complete,
        "batch_in_epoch": batch,
        "step": step,
        "model": model.state_dict(),
        "optimizer": optimizer.state_dict(),
        "scheduler": scheduler.state_dict(),
        "config": ckpt.config_to_dict(model.config),
        "train_config": config.to_dict(),
        "rng": ckpt.get_rng_state(),
    }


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


def train(config: TrainConfig, progress: Optional[Progress] = None) -> TrainResult:
    """Train the model ``config`` describes; see :mod:`mvsblocks.train` and ``docs/training.md``.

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
        return _train(config, ctx, progress)
    finally:
        teardown(ctx)


def _train(config: TrainConfig, ctx: DistContext, progress: Optional[Progress]) -> TrainResult:
    if config.sync_bn and ctx.distributed and ctx.device.type == "cpu":
        raise ValueError("--sync-bn needs CUDA (SyncBatchNorm does not synchronise CPU tensors); drop it on the CPU")
    resume = ckpt.read_training_checkpoint(config.resume) if config.resume else None
    run_dir = Path(config.out) if config.out else (Path(resume["path"]).parent if resume else None)
    _check_run_folder(config, run_dir, resume)
    barrier(ctx)  # every rank has checked the folder before rank 0 writes into it

    _seed_everything(config.seed)
    if ctx.device.type == "cuda":
        torch.backends.cudnn.benchmark = False
    model_config = config.model_config()
    if resume is not None:
        stored = ckpt.model_config_from_dict(resume["config"])
        differences = _config_differences(stored, model_config)
        if differences:
            raise ValueError(
                f"{resume['path']} was trained with another model configuration: " + "; ".join(differences)
            )
    model = DDRNet(model_config)
    if config.sync_bn:
        model = nn.SyncBatchNorm.convert_sync_batchnorm(model)
    model.to(ctx.device)
    loss_fn = model.loss()
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    scheduler = torch.optim.lr_scheduler.MultiStepLR(optimizer, milestones=list(config.milestones), gamma=0.5)

    start_epoch, skip, step = 0, 0, 0
    if resume is not None:
        model.load_state_dict(resume["model"])
        optimizer.load_state_dict(resume["optimizer"])
        scheduler.load_state_dict(resume["scheduler"])
        if sorted(scheduler.milestones.elements()) != sorted(config.milestones):
            logger.warning(
                "resumed LR milestones %s differ from those of --epochs %d (%s); keeping the checkpoint's",
                sorted(scheduler.milestones.elements()),
                config.epochs,
                list(config.milestones),
            )
        ckpt.set_rng_state(resume["rng"])
        step = int(resume["step"])
        if resume.get("epoch_complete", True):
            start_epoch = int(resume["epoch"]) + 1
        else:
            start_epoch, skip = int(resume["epoch"]), int(resume["batch_in_epoch"])
        if ctx.is_main:
            logger.info("resumed %s: epoch %d, step %d", resume["path"], start_epoch, step)
    del resume

    network: nn.Module = model
    if ctx.distributed:
        device_ids = [ctx.device.index] if ctx.device.type == "cuda" else None
        network = DistributedDataParallel(model, device_ids=device_ids)

    train_set, val_set = build_datasets(config)
    sampler = train_sampler(train_set, config, ctx)
    per_epoch = steps_per_epoch(sampler, config)

    if ctx.is_main and run_dir is not None:
        run_dir.mkdir(parents=True, exist_ok=True)
        if config.resume is None:
            ckpt.atomic_write_text(json.dumps(config.to_dict(), indent=2) + "\n", run_dir / CONFIG_FILE)
            (run_dir / METRICS_FILE).unlink(missing_ok=True)
    if ctx.is_main:
        logger.info(
            "training %s sampler on %d item(s) (%d step(s)/epoch, %d process(es)), epochs %d, LR milestones %s",
            config.sampler,
            len(train_set),  # type: ignore[arg-type]
            per_epoch,
            ctx.world_size,
            config.epochs,
            list(config.milestones),
        )

    losses: list[float] = []
    records: list[dict[str, Any]] = []
    last_checkpoint: Optional[Path] = None
    epoch, complete = (start_epoch, False) if skip else (start_epoch - 1, True)
    done_in_epoch = skip
    stopped = config.max_steps is not None and step >= config.max_steps
    if ctx.is_main and (stopped or start_epoch >= config.epochs):
        logger.info("nothing to train: the run is at epoch %d of %d, step %d", start_epoch, config.epochs, step)
    first_step = True
    for epoch in range(start_epoch, start_epoch if stopped else config.epochs):
        started = time.perf_counter()
        done_in_epoch = skip if epoch == start_epoch else 0
        loader = train_loader(train_set, sampler, config, ctx, epoch, done_in_epoch)
        batches: Any = loader
        if ctx.is_main and progress is not None:
            batches = _wrap(
                progress, loader, desc=f"epoch {epoch + 1}/{config.epochs}", total=per_epoch - done_in_epoch
            )
        network.train()
        loss_sum, loss_count = 0.0, 0
        for batch in batches:
            check_ground_truth(batch)
            batch = move_batch(batch, ctx.device)
            out = network(batch["imgs"], batch["proj_matrices"], batch["depth_values"])
            loss, _ = loss_fn(out, batch["depth"], batch["mask"])
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if first_step:
                first_step = False
                missing = _missing_gradients(model)
                if missing:
                    message = f"parameters without a gradient after the first step: {missing[:10]}"
                    if ctx.distributed:
                        raise RuntimeError(message + " (DistributedDataParallel needs every parameter in the loss)")
                    logger.warning(message)
            optimizer.step()
            step += 1
            done_in_epoch += 1
            value = float(loss.detach())
            losses.append(value)
            loss_sum, loss_count = loss_sum + value, loss_count + 1
            _set_postfix(batches, loss=f"{loss_sum / loss_count:.4g}")
            if config.max_steps is not None and step >= config.max_steps:
                stopped = True
                break
        complete = done_in_epoch >= per_epoch
        epoch_lr = optimizer.param_groups[0]["lr"]
        if complete:
            scheduler.step()
        totals = all_reduce_sum(torch.tensor([loss_sum, float(loss_count)], dtype=torch.float64), ctx)
        train_loss = float(totals[0] / totals[1]) if totals[1] > 0 else None
        record: dict[str, Any] = {
            "epoch": epoch,
            "step": step,
            "epoch_complete": complete,
            "lr": epoch_lr,
            "train_loss": train_loss,
            "time_s": round(time.perf_counter() - started, 3),
        }
        if ctx.is_main:
            logger.info(
                "epoch %d/%d: step %d, train loss %s, lr %.3g, %.1f s",
                epoch + 1,
                config.epochs,
                step,
                f"{train_loss:.4f}" if train_loss is not None else "n/a",
                record["lr"],
                record["time_s"],
            )
        last = epoch + 1 == config.epochs
        due = config.val_every > 0 and ((complete and ((epoch + 1) % config.val_every == 0 or last)) or stopped)
        if due and len(val_set) > 0:  # type: ignore[arg-type]
            broadcast_buffers(model, ctx)
            record.update(validate(model, loss_fn, val_loader(val_set, config, ctx), ctx))
            records.append(record)
            if ctx.is_main:
                logger.info(
                    "validation after epoch %d: MAE %.3f, within 1/2/4 intervals %.3f/%.3f/%.3f, stage-1 coverage %s",
                    epoch + 1,
                    record["mae"] if record["mae"] is not None else float("nan"),
                    *(record[f"within_{t}"] or 0.0 for t in (1, 2, 4)),
                    record.get("stage1_coverage"),
                )
                if run_dir is not None:
                    _append_jsonl(run_dir / METRICS_FILE, record)
        if ctx.is_main and run_dir is not None:
            payload = _payload(model, optimizer, scheduler, config, epoch, complete, done_in_epoch, step)
            last_checkpoint = ckpt.atomic_save(
                payload, run_dir / ckpt.checkpoint_name(epoch, complete, step), force=config.force
            )
        barrier(ctx)
        if stopped:
            break
    return TrainResult(run_dir, epoch, complete, step, tuple(losses), tuple(records), last_checkpoint, model)
