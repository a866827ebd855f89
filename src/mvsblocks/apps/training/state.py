"""Everything a run needs before its first step, built in one fixed order: :func:`build_state`.

The order is part of the trainer's contract. A resumed run is bitwise the uninterrupted one because the
RNG-consuming operations always come in the same order: seeding → model construction → (resume: the RNG
restore) → datasets and sampler (each epoch's loader is seeded on its own). A fresh run's ``init_weights``
replace the constructed model's weights right after its construction, without drawing from the RNG.
"""

from __future__ import annotations

import dataclasses
import logging
import random
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch
from torch import nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import Dataset, DistributedSampler

from mvsblocks.apps.training import checkpoint as ckpt
from mvsblocks.apps.training.config import TrainConfig
from mvsblocks.apps.training.data import build_datasets, steps_per_epoch, train_sampler
from mvsblocks.apps.training.distributed import DistContext, barrier
from mvsblocks.apps.training.initial_weights import config_differences, load_initial_weights
from mvsblocks.apps.training.resumed import check_resumed_options
from mvsblocks.apps.training.run_folder import check_run_folder, prepare_run_folder
from mvsblocks.models import DDRNet
from mvsblocks.validation import RangeError

__all__ = ["TrainState", "build_state"]

logger = logging.getLogger("mvsblocks.train")


@dataclass
class TrainState:
    """What the training steps share; ``step`` advances, the rest is fixed after :func:`build_state`.

    Attributes:
        config, ctx: the options and this process's place in the run.
        run_dir: the run folder (``None``: nothing is written).
        model: the model (unwrapped); ``network`` is what the steps call (DistributedDataParallel or model).
        loss_fn, optimizer, scheduler: the loss, Adam and the milestone schedule.
        train_set, val_set, sampler: the data; ``per_epoch`` optimiser steps make one epoch.
        start_epoch, skip: the epoch to start in and the steps of it already done (resumed inside it).
        step: optimiser steps done in total; ``skipped``: non-finite steps skipped in total.
        resumed_at: the position key of the resumed checkpoint (``None``: a fresh run).
        carried: the totals of the resumed epoch so far (``{"loss_sum", "loss_count", "skipped_steps"}``;
            the loss on rank 0 only, as the totals are summed over the ranks), empty if none.
    """

    config: TrainConfig
    ctx: DistContext
    run_dir: Optional[Path]
    model: nn.Module
    loss_fn: nn.Module
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.MultiStepLR
    network: nn.Module
    train_set: Dataset
    val_set: Dataset
    sampler: DistributedSampler
    per_epoch: int
    start_epoch: int
    skip: int
    step: int
    skipped: int = 0
    resumed_at: Optional[tuple[int, int]] = None
    carried: dict[str, Any] = dataclasses.field(default_factory=dict)


def build_state(config: TrainConfig, ctx: DistContext) -> TrainState:
    """Check the run folder, seed, build the model and optimiser, resume, wrap for DDP, build the data.

    Raises:
        FileExistsError, FileNotFoundError, ValueError: see :func:`mvsblocks.apps.training.train`.
    """
    config, resume, run_dir = _open_run_folder(config, ctx)
    model, loss_fn, optimizer, scheduler = _build_model(config, ctx, resume)
    position = _restore(config, ctx, (model, optimizer, scheduler), resume) if resume is not None else (0, 0, 0)
    progress = _resumed_progress(resume, ctx) if resume is not None else (0, None, {})
    del resume  # the checkpoint's tensors are no longer needed
    network: nn.Module = model
    if ctx.distributed:
        device_ids = [ctx.device.index] if ctx.device.type == "cuda" else None
        network = DistributedDataParallel(model, device_ids=device_ids)
    train_set, val_set = build_datasets(config)
    sampler = train_sampler(train_set, config, ctx)
    per_epoch = steps_per_epoch(sampler, config)
    start_epoch, skip, step = position
    state = TrainState(
        config, ctx, run_dir, model, loss_fn, optimizer, scheduler, network,
        train_set, val_set, sampler, per_epoch, start_epoch, skip, step, *progress,
    )  # fmt: skip
    _write_run_files(state)
    return state


def _open_run_folder(
    config: TrainConfig, ctx: DistContext
) -> tuple[TrainConfig, Optional[dict[str, Any]], Optional[Path]]:
    """Read the checkpoint to resume (if any) and check the options against it, pick and check the run folder.

    Returns the options (a resumed run's: :func:`~mvsblocks.apps.training.resumed.check_resumed_options`), the
    checkpoint and the run folder; every rank waits.
    """
    if config.sync_bn and ctx.distributed and ctx.device.type == "cpu":
        raise ValueError("--sync-bn needs CUDA (SyncBatchNorm does not synchronise CPU tensors); drop it on the CPU")
    resume = ckpt.read_training_checkpoint(config.resume) if config.resume else None
    if resume is not None:
        config = check_resumed_options(config, resume)
    run_dir = Path(config.out) if config.out else (Path(resume["path"]).parent if resume else None)
    check_run_folder(config, run_dir, resume)
    barrier(ctx)  # every rank has checked the folder before rank 0 writes into it
    return config, resume, run_dir


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def _check_init_weights_on_resume(config: TrainConfig, resume: Mapping[str, Any]) -> None:
    """A resumed run keeps its checkpoint's weights: ``init_weights`` must be unset or the one it started from."""
    stored = resume["train_config"].get("init_weights") if isinstance(resume.get("train_config"), Mapping) else None
    if config.init_weights is not None and config.init_weights != stored:
        started = f"started from `init_weights` {stored!r}" if stored is not None else "started without `init_weights`"
        raise RangeError(
            f"`init_weights` {config.init_weights!r} with `resume`: a resumed run continues from the weights of "
            f"{resume['path']} (its run {started}); leave `init_weights` unset, or start a new run from that "
            "checkpoint",
            argument="init_weights",
            got=config.init_weights,
        )


def _build_model(config: TrainConfig, ctx: DistContext, resume: Optional[Mapping[str, Any]]) -> tuple[Any, ...]:
    """Seed, then build the model (refusing another configuration than the resumed one) and its optimiser."""
    _seed_everything(config.seed)
    if ctx.device.type == "cuda":
        torch.backends.cudnn.benchmark = False
    if resume is not None:
        differences = config_differences(ckpt.model_config_from_dict(resume["config"]), config.model)
        if differences:
            raise ValueError(
                f"{resume['path']} was trained with another model configuration: " + "; ".join(differences)
            )
        _check_init_weights_on_resume(config, resume)
    model = DDRNet(config.model).set_kernels(config.kernels)
    if config.init_weights is not None and resume is None:
        weights = load_initial_weights(model, config.init_weights)
        if ctx.is_main:
            logger.info("initialised the model from %s", weights.description)
    if config.sync_bn:
        model = nn.SyncBatchNorm.convert_sync_batchnorm(model)
    model.to(ctx.device)
    loss_fn = model.loss()
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    scheduler = torch.optim.lr_scheduler.MultiStepLR(optimizer, milestones=list(config.milestones), gamma=0.5)
    return model, loss_fn, optimizer, scheduler


def _restore(
    config: TrainConfig, ctx: DistContext, modules: tuple[nn.Module, Any, Any], resume: Mapping[str, Any]
) -> tuple[int, int, int]:
    """Load the model, optimiser, scheduler and RNG states; returns ``(start_epoch, skip, step)``."""
    model, optimizer, scheduler = modules
    model.load_state_dict(resume["model"])
    optimizer.load_state_dict(resume["optimizer"])
    scheduler.load_state_dict(resume["scheduler"])
    stored = sorted(scheduler.milestones.elements())
    if stored != sorted(config.milestones):
        logger.warning(
            "resumed LR milestones %s differ from those of --epochs %d (%s); keeping the checkpoint's",
            stored,
            config.epochs,
            list(config.milestones),
        )
    ckpt.set_rng_state(resume["rng"])
    step = int(resume["step"])
    if resume.get("epoch_complete", True):
        start_epoch, skip = int(resume["epoch"]) + 1, 0
    else:
        start_epoch, skip = int(resume["epoch"]), int(resume["batch_in_epoch"])
    if ctx.is_main:
        logger.info("resumed %s: epoch %d, step %d", resume["path"], start_epoch, step)
    return start_epoch, skip, step


def _resumed_progress(resume: Mapping[str, Any], ctx: DistContext) -> tuple[int, tuple[int, int], dict[str, Any]]:
    """``(skipped, resumed_at, carried)`` of a resumed checkpoint (see :class:`TrainState`)."""
    complete = bool(resume.get("epoch_complete", True))
    carried: dict[str, Any] = {}
    totals = resume.get("epoch_totals")
    if not complete and isinstance(totals, Mapping):
        carried = {"skipped_steps": int(totals.get("skipped_steps", 0))}
        if ctx.is_main:
            carried.update(loss_sum=float(totals["loss_sum"]), loss_count=int(totals["loss_count"]))
    elif not complete and ctx.is_main:
        logger.warning("%s holds no epoch totals (older): the epoch's train loss covers the rest only", resume["path"])
    resumed_at = ckpt.position_key(int(resume["epoch"]), complete, int(resume["step"]))
    return int(resume.get("skipped_steps", 0)), resumed_at, carried


def _write_run_files(state: TrainState) -> None:
    config, ctx = state.config, state.ctx
    if not ctx.is_main:
        return
    if state.run_dir is not None:
        prepare_run_folder(config, state.run_dir, state.resumed_at)
    logger.info(
        "training %s sampler on %d item(s) (%d step(s)/epoch, %d process(es)), epochs %d, LR milestones %s",
        config.model.sampler,
        len(state.train_set),  # type: ignore[arg-type]
        state.per_epoch,
        ctx.world_size,
        config.epochs,
        list(config.milestones),
    )
