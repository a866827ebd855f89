"""Datasets, samplers and loaders of the trainer.

Training order comes from a :class:`~torch.utils.data.DistributedSampler` (also in one process, with one
replica), so it depends only on ``(seed, epoch)``; ``set_epoch`` is called every epoch. A resumed
mid-epoch run skips the batches the checkpoint already consumed. Validation shards the items over
ranks without padding (rank ``r`` takes items ``r, r + N, ...``), so all-reduced sums equal the
single-process ones.
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Optional

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, DistributedSampler, Sampler, Subset

from mvsblocks.training.config import TrainConfig
from mvsblocks.training.distributed import DistContext

__all__ = ["SkipSampler", "build_datasets", "train_loader", "val_loader"]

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


def build_datasets(config: TrainConfig) -> tuple[Dataset, Dataset]:
    """The training and validation datasets the config describes."""
    if config.synthetic:
        from mvsblocks.data import SyntheticMVSDataset

        size = {
            "num_views": config.views,
            "height": config.height,
            "width": config.width,
            "num_depth": config.num_depth,
        }
        train = SyntheticMVSDataset(config.train_size, seed=config.data_seed, **size)
        val = SyntheticMVSDataset(config.val_size, seed=config.data_seed + 1, **size)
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


def train_loader(
    dataset: Dataset, sampler: DistributedSampler, config: TrainConfig, ctx: DistContext, epoch: int, skip_batches: int
) -> DataLoader:
    """The loader of one epoch: ``set_epoch``, skip already-done batches, seeded generator and workers."""
    sampler.set_epoch(epoch)
    generator = torch.Generator().manual_seed(_mix(config.seed, epoch, ctx.rank))
    return DataLoader(
        dataset,
        batch_size=config.batch_size,
        sampler=SkipSampler(sampler, skip_batches * config.batch_size),
        drop_last=True,
        num_workers=config.num_workers,
        worker_init_fn=_seed_worker,
        generator=generator,
        pin_memory=ctx.device.type == "cuda",
    )


def val_loader(dataset: Dataset, config: TrainConfig, ctx: DistContext) -> DataLoader:
    """The validation loader of this rank's shard (no shuffling, no padding)."""
    return DataLoader(
        dataset,
        batch_size=config.batch_size,
        sampler=_Shard(len(dataset), ctx.rank, ctx.world_size),  # type: ignore[arg-type]
        num_workers=config.num_workers,
        worker_init_fn=_seed_worker,
        generator=torch.Generator().manual_seed(_mix(config.seed, -1, ctx.rank)),
        pin_memory=ctx.device.type == "cuda",
    )
