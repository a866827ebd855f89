"""Process-group set-up for ``torchrun`` and the few collectives the trainer needs.

Under ``torchrun --nproc_per_node=N`` the environment holds ``RANK``, ``WORLD_SIZE`` and ``LOCAL_RANK``
(plus ``MASTER_ADDR``/``MASTER_PORT``); :func:`setup` then joins the process group with ``gloo`` on the
CPU or ``nccl`` on CUDA. Without them (or with ``WORLD_SIZE=1``) training runs in one process.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Optional

import torch
import torch.distributed as dist

__all__ = ["DistContext", "all_reduce_sum", "barrier", "broadcast_buffers", "setup", "teardown"]


@dataclass(frozen=True)
class DistContext:
    """Where this process stands.

    Attributes:
        rank: global rank (0 in a single process).
        world_size: number of processes.
        local_rank: rank on this machine (selects the CUDA device).
        device: the device this process trains on.
        owns_group: whether :func:`setup` created the process group (and :func:`teardown` destroys it).
    """

    rank: int
    world_size: int
    local_rank: int
    device: torch.device
    owns_group: bool = False

    @property
    def distributed(self) -> bool:
        """Whether more than one process takes part."""
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        """Rank 0: the only process that writes files, logs summaries and shows progress."""
        return self.rank == 0


def _env_int(name: str, default: int) -> int:
    value = os.environ.get(name)
    if value is None or value == "":
        return default
    try:
        return int(value)
    except ValueError:
        raise ValueError(f"environment variable {name}={value!r} is not an integer") from None


def setup(device: Optional[str] = None) -> DistContext:
    """Join the process group described by the environment (if any) and pick the device.

    Args:
        device: ``"cpu"``, ``"cuda"`` or ``None`` (CUDA when available). Distributed CUDA runs use
            ``cuda:LOCAL_RANK``.
    """
    kind = device or ("cuda" if torch.cuda.is_available() else "cpu")
    if kind == "cuda" and not torch.cuda.is_available():
        raise ValueError("device 'cuda' was requested but CUDA is not available; pass --device cpu")
    world_size = _env_int("WORLD_SIZE", 1)
    rank = _env_int("RANK", 0)
    local_rank = _env_int("LOCAL_RANK", 0)
    owns_group = False
    if world_size > 1:
        if kind == "cuda":
            torch.cuda.set_device(local_rank)
        if not dist.is_initialized():
            dist.init_process_group(backend="nccl" if kind == "cuda" else "gloo", init_method="env://")
            owns_group = True
        rank, world_size = dist.get_rank(), dist.get_world_size()
    torch_device = torch.device(f"cuda:{local_rank}" if kind == "cuda" and world_size > 1 else kind)
    return DistContext(rank, world_size, local_rank, torch_device, owns_group)


def teardown(ctx: DistContext) -> None:
    """Wait for every rank and destroy the process group if :func:`setup` created it."""
    if ctx.distributed and dist.is_initialized():
        dist.barrier()
        if ctx.owns_group:
            dist.destroy_process_group()


def barrier(ctx: DistContext) -> None:
    """``dist.barrier()`` in a distributed run, nothing otherwise."""
    if ctx.distributed:
        dist.barrier()


def all_reduce_sum(values: torch.Tensor, ctx: DistContext) -> torch.Tensor:
    """Sum ``values`` (float64 on the CPU is fine for gloo; moved to the device for nccl) over ranks."""
    if not ctx.distributed:
        return values
    tensor = values.to(ctx.device)
    dist.all_reduce(tensor, op=dist.ReduceOp.SUM)
    return tensor.to(values.device)


def broadcast_buffers(module: torch.nn.Module, ctx: DistContext) -> None:
    """Copy rank 0's buffers (BatchNorm running statistics) to every rank."""
    if not ctx.distributed:
        return
    for buffer in module.buffers():
        dist.broadcast(buffer, src=0)
