"""Datasets, samplers and loaders of the trainer, and the clock of the steps' data wait.

Training order comes from a :class:`~torch.utils.data.DistributedSampler` (also in one process, with one
replica), so it depends only on ``(seed, epoch)``; ``set_epoch`` is called every epoch. A resumed
mid-epoch run skips the batches the checkpoint already consumed. Validation shards the items over
ranks without padding (rank ``r`` takes items ``r, r + N, ...``), so all-reduced sums equal the
single-process ones.

Synthetic items come from :class:`~mvsblocks.synthetic.SyntheticMVSDataset` (``scenes="classic"``) or
:class:`~mvsblocks.synthetic.RealisticMVSDataset` (``"realistic"``; with ``mixed_shapes`` each item
draws its view count, size and plane count, so batches hold one item). They are rendered once and kept
(:class:`~mvsblocks.data.cache.CachedDataset`, up to ``cache_mib`` for the training and validation sets
together), so only the first epoch renders; it does so ahead of the steps in ``num_workers`` DataLoader
workers (by default 1 for synthetic data), and an epoch whose items are all cached loads in the main
process. A cached item equals a fresh render and the order is the sampler's, so the batches are the same
with or without the cache and the workers.
:class:`StepClock` measures how long each step waits for its batch.
"""

from __future__ import annotations

import math
import random
import statistics
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, DistributedSampler, Sampler, Subset

from mvsblocks.apps.training.config import TrainConfig
from mvsblocks.apps.training.distributed import DistContext
from mvsblocks.data.cache import CachedDataset, ItemCache

__all__ = ["SkipSampler", "StepClock", "build_datasets", "train_loader", "val_loader"]

_MASK63 = (1 << 63) - 1


def _mix(*values: int) -> int:
    seed = 0x9E3779B97F4A7C15
    for value in values:
        seed = (seed * 6364136223846793005 + int(value) + 1442695040888963407) & _MASK63
    return seed


def _scan_spec(names: Optional[Sequence[str]]):
    """``None``, a list file (one entry naming an existing file) or a list of scan names."""
    if names is None:
        return None
    if len(names) == 1 and Path(names[0]).is_file():
        return names[0]
    return list(names)


def _folder_datasets(config: TrainConfig) -> tuple[Dataset, Dataset]:
    from mvsblocks.data import MVSDataset

    common = {
        "num_views": config.views,
        "num_depth": config.num_depth,
        "interval_scale": config.interval_scale,
        "resize_hw": tuple(config.resize) if config.resize is not None else None,
        "size_multiple": config.model.size_multiple,
    }
    val_lights = {"lights": (3,)} if config.layout == "dtu_train" else {}
    train_spec, val_spec = _scan_spec(config.scans), _scan_spec(config.val_scans)
    if val_spec is not None:
        train = MVSDataset(config.data, config.layout, train_spec, **common)
        val = MVSDataset(config.data, config.layout, val_spec, **common, **val_lights)
        return train, val
    everything = MVSDataset(config.data, config.layout, train_spec, **common)
    scans = list(everything.scans)
    if len(scans) >= 2:
        held = max(1, math.ceil(config.val_fraction * len(scans)))
        held = min(held, len(scans) - 1)
        train = MVSDataset(config.data, config.layout, scans[:-held], **common)
        val = MVSDataset(config.data, config.layout, scans[-held:], **common, **val_lights)
        return train, val
    # a single scan: hold out its last samples (reference views) instead
    n = len(everything)
    if n < 2:
        raise ValueError(f"{config.data}: scan {scans[0]!r} has {n} sample(s); cannot hold out a validation split")
    held = min(max(1, math.ceil(config.val_fraction * n)), n - 1)
    return Subset(everything, range(n - held)), Subset(everything, range(n - held, n))


def _synthetic_datasets(config: TrainConfig) -> tuple[Dataset, Dataset]:
    """The generated training and validation scenes (``scenes``: classic or a preset), seeds ``data_seed`` (+1)."""
    size = {"num_views": config.views, "height": config.height, "width": config.width}
    if config.scenes != "classic":
        from mvsblocks.synthetic import SCENE_PRESETS, RealisticMVSDataset

        num_depth = None if config.mixed_shapes else config.num_depth  # None: each item draws its planes
        realism = SCENE_PRESETS[config.scenes]
        options = {**size, "num_depth": num_depth, "mixed_shapes": config.mixed_shapes, "realism": realism}
        train = RealisticMVSDataset(config.train_size, seed=config.data_seed, split="train", **options)
        val = RealisticMVSDataset(config.val_size, seed=config.data_seed + 1, split="train", **options)
        return train, val
    from mvsblocks.synthetic import SyntheticMVSDataset

    size["num_depth"] = config.num_depth
    train = SyntheticMVSDataset(config.train_size, seed=config.data_seed, **size)
    return train, SyntheticMVSDataset(config.val_size, seed=config.data_seed + 1, **size)


def build_datasets(config: TrainConfig) -> tuple[Dataset, Dataset]:
    """The training and validation datasets the config describes."""
    if config.synthetic:
        train, val = _synthetic_datasets(config)
        if config.cache_mib > 0:
            cache = ItemCache(config.cache_mib * 2**20)
            return CachedDataset(train, cache, "train"), CachedDataset(val, cache, "val")
        return train, val
    if not Path(config.data).is_dir():
        raise FileNotFoundError(f"data folder not found: {config.data} (or pass --data synthetic)")
    return _folder_datasets(config)


class SkipSampler(Sampler[int]):
    """``sampler`` without its first ``skip`` indices (resuming inside an epoch)."""

    def __init__(self, sampler: Sampler[int], skip: int) -> None:
        self.sampler = sampler
        self.skip = skip

    def __iter__(self) -> Iterator[int]:
        for position, index in enumerate(self.sampler):
            if position >= self.skip:
                yield index

    def __len__(self) -> int:
        return max(0, len(self.sampler) - self.skip)  # type: ignore[arg-type]


class _Shard(Sampler[int]):
    def __init__(self, length: int, rank: int, world_size: int) -> None:
        self.indices = list(range(rank, length, world_size))

    def __iter__(self) -> Iterator[int]:
        return iter(self.indices)

    def __len__(self) -> int:
        return len(self.indices)


def _seed_worker(worker_id: int) -> None:
    torch.set_num_threads(1)  # the workers share the cores with the steps
    seed = torch.initial_seed() % 2**32
    np.random.seed(seed)
    random.seed(seed)


def train_sampler(dataset: Dataset, config: TrainConfig, ctx: DistContext) -> DistributedSampler:
    """The training sampler (shuffled by ``(seed, epoch)``, sharded over ranks)."""
    return DistributedSampler(
        dataset, num_replicas=ctx.world_size, rank=ctx.rank, shuffle=True, seed=config.seed, drop_last=False
    )


def steps_per_epoch(sampler: Sampler, config: TrainConfig) -> int:
    """Optimiser steps in one epoch (incomplete last batches are dropped)."""
    steps = len(sampler) // config.batch_size  # type: ignore[arg-type]
    if steps < 1:
        raise ValueError(
            f"the training set gives {len(sampler)} item(s) per process, fewer than --batch-size "  # type: ignore[arg-type]
            f"{config.batch_size}: lower the batch size or add data"
        )
    return steps


class _Batches:
    """A DataLoader's batches; with workers over a :class:`CachedDataset`, their items are stored on the way."""

    def __init__(self, loader: DataLoader, cached: Optional[CachedDataset]) -> None:
        self.loader, self.cached = loader, cached

    def __len__(self) -> int:
        return len(self.loader)

    def __iter__(self) -> Iterator[Any]:
        if self.cached is None:
            return iter(self.loader)
        return self.cached.filling(self.loader, self.loader.batch_sampler)  # type: ignore[arg-type]


def _loader(
    dataset: Dataset, sampler: Sampler[int], config: TrainConfig, ctx: DistContext, seed: int, *, train: bool
) -> Iterable[Any]:
    """The batches of ``sampler``'s items: workers unless every item is cached, cached items stored."""
    workers = config.num_workers
    if workers is None:  # synthetic items render ahead of the steps in a worker; validation is short
        workers = 1 if train and config.synthetic else 0
    cached = dataset if isinstance(dataset, CachedDataset) else None
    if cached is not None and workers > 0 and cached.holds(sampler):
        workers = 0  # nothing to render: copying the items out of the cache is faster than any worker
    loader = DataLoader(
        dataset,
        batch_size=config.batch_size,
        sampler=sampler,
        drop_last=train,
        num_workers=workers,
        worker_init_fn=_seed_worker,
        generator=torch.Generator().manual_seed(seed),
        pin_memory=ctx.device.type == "cuda",
    )
    return _Batches(loader, cached if workers > 0 else None)


def train_loader(
    dataset: Dataset, sampler: DistributedSampler, config: TrainConfig, ctx: DistContext, epoch: int, skip_batches: int
) -> Iterable[Any]:
    """The batches of one epoch (with ``len``): ``set_epoch``, skip already-done batches, seeded workers."""
    sampler.set_epoch(epoch)
    skipping = SkipSampler(sampler, skip_batches * config.batch_size)
    return _loader(dataset, skipping, config, ctx, _mix(config.seed, epoch, ctx.rank), train=True)


def val_loader(dataset: Dataset, config: TrainConfig, ctx: DistContext) -> Iterable[Any]:
    """The validation batches of this rank's shard (no shuffling, no padding)."""
    shard = _Shard(len(dataset), ctx.rank, ctx.world_size)  # type: ignore[arg-type]
    return _loader(dataset, shard, config, ctx, _mix(config.seed, -1, ctx.rank), train=False)


class StepClock:
    """The wall-clock of one epoch's steps: how long each step waited for its batch, and each whole step.

    A step starts when the loader is asked for its batch (``next``); its *wait* lasts until the batch is
    ready on the device (``prepare``, e.g. the move), and the step ends at :meth:`step_done`. So the wait
    is a part of the step, and the steps' sum is the time spent in them.

    Example:
        >>> clock = StepClock()
        >>> for batch in clock.batches(range(3), prepare=lambda b: b * 2):
        ...     clock.step_done()
        >>> len(clock.steps), 0 <= clock.wait_s <= sum(clock.steps)
        (3, True)
    """

    def __init__(self) -> None:
        self.waits: list[float] = []
        self.steps: list[float] = []
        self._started: Optional[float] = None

    def batches(self, iterable: Iterable[Any], prepare: Optional[Callable[[Any], Any]] = None) -> Iterator[Any]:
        """The batches of ``iterable`` (through ``prepare``), each one's wait timed."""
        iterator = iter(iterable)
        while True:
            started = time.perf_counter()
            try:
                batch = next(iterator)
            except StopIteration:
                return
            if prepare is not None:
                batch = prepare(batch)
            self.waits.append(time.perf_counter() - started)
            self._started = started
            yield batch

    def step_done(self) -> None:
        """End the step of the last batch."""
        if self._started is None:
            raise RuntimeError("step_done() without a batch")
        self.steps.append(time.perf_counter() - self._started)
        self._started = None

    @property
    def wait_s(self) -> float:
        """Seconds waited for the batches of the finished steps."""
        return float(sum(self.waits[: len(self.steps)]))

    @property
    def median_step_s(self) -> Optional[float]:
        """The median seconds per finished step (``None``: none)."""
        return statistics.median(self.steps) if self.steps else None

    def sums(self) -> list[float]:
        """``[median step, 1 (0 without steps), wait, steps' sum]``: what :meth:`fields` reads, summed over ranks."""
        median = self.median_step_s
        return [median or 0.0, float(median is not None), self.wait_s, float(sum(self.steps))]

    @staticmethod
    def fields(sums: Sequence[float], world_size: int = 1) -> dict[str, Optional[float]]:
        """The epoch record's timings from the :meth:`sums` of ``world_size`` ranks (means over the ranks).

        Example:
            >>> StepClock.fields([0.5, 1.0, 0.3, 2.0])
            {'step_time_s': 0.5, 'data_wait_s': 0.3, 'data_wait_share': 0.15}
        """
        median_sum, ranks, wait, total = sums
        return {
            "step_time_s": round(median_sum / ranks, 4) if ranks else None,
            "data_wait_s": round(wait / max(world_size, 1), 3),
            "data_wait_share": round(min(wait / total, 1.0), 4) if total > 0 else None,
        }
