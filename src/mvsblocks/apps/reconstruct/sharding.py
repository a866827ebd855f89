"""A reconstruction shared by the ranks of ``torchrun``: who does what, and how they agree.

Under ``torchrun --nproc_per_node N -m mvsblocks reconstruct ...`` (or any launcher that sets ``RANK``,
``WORLD_SIZE``, ``LOCAL_RANK``, ``MASTER_ADDR`` and ``MASTER_PORT``), :func:`open_ranks` joins the process
group through :func:`mvsblocks.apps.training.distributed.setup` (gloo on the CPU, NCCL on CUDA, each rank
on ``cuda:LOCAL_RANK``). Without them the run is one process, a world of size 1, and every call here is a
plain function call.

The ranks agree through two calls only, both over a gloo group of their own (objects, not tensors, and
a long timeout: rank 0 may run SfM while the others wait):

- :meth:`Ranks.main_only`: rank 0 runs a step (the lock, the manifest, the range pass, the plan) and
  every rank gets its result, or, if it failed, an error naming rank 0's;
- :meth:`Ranks.each`: every rank runs its step (its depth maps, its share of fusion) and every rank gets
  the list of all results, or, if any rank failed, an error naming the ranks that failed.

So a failure on one rank stops every rank at the next step instead of leaving them waiting, and rank 0
still releases the lock and discards a ``--force`` run's staging folder.

Shares are contiguous runs of the views in ``pair.txt`` order (:func:`balanced_shares`), balanced by a
cost per view (pixels times the views read), so that concatenating the ranks' results in rank order gives
the one-process order.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import timedelta
from typing import Any, Callable, Optional, TypeVar

import torch
import torch.distributed as dist

from mvsblocks.apps.training.distributed import DistContext, setup, teardown
from mvsblocks.apps.weights import resolve_device

__all__ = ["COORDINATION_TIMEOUT", "RankFailedError", "Ranks", "balanced_shares", "open_ranks"]

logger = logging.getLogger(__name__)

T = TypeVar("T")

#: How long a rank waits for the others at one step (rank 0's SfM of thousands of photos included).
COORDINATION_TIMEOUT = timedelta(hours=24)


class RankFailedError(RuntimeError):
    """Another rank of a sharded reconstruction failed (its error is in the message); this rank stopped too."""


@dataclass(frozen=True)
class Ranks:
    """This process's place in a (possibly one-process) reconstruction.

    Attributes:
        context: the rank, world size, local rank and device
            (:class:`~mvsblocks.apps.training.distributed.DistContext`; ``cuda:LOCAL_RANK`` for a sharded CUDA run).
        group: the gloo group the ranks agree over (``None`` in one process).
    """

    context: DistContext
    group: Any = None

    @property
    def rank(self) -> int:
        """The global rank (0 in one process)."""
        return self.context.rank

    @property
    def world_size(self) -> int:
        """The number of processes."""
        return self.context.world_size

    @property
    def device(self) -> torch.device:
        """The device this rank computes on."""
        return self.context.device

    @property
    def is_main(self) -> bool:
        """Rank 0: it holds the lock, writes the manifest, ``ranges.json``, ``pair.txt`` and ``fused.ply``."""
        return self.context.is_main

    def main_only(self, step: Callable[[], T]) -> T:
        """Run ``step`` on rank 0 and return its result on every rank.

        Raises:
            RankFailedError: on the other ranks, when ``step`` raised on rank 0 (which re-raises its own error).
        """
        if self.world_size == 1:
            return step()
        box: list[Any] = [None]
        error: Optional[BaseException] = None
        if self.is_main:
            try:
                box[0] = (True, step())
            except BaseException as caught:  # Ctrl-C included: the others must not wait for a result
                error = caught
                box[0] = (False, f"{type(caught).__name__}: {caught}")
        dist.broadcast_object_list(box, src=0, group=self.group)
        if error is not None:
            raise error
        ok, value = box[0]
        if not ok:
            raise RankFailedError(f"rank 0 of the sharded reconstruction failed: {value}")
        return value

    def each(self, step: Callable[[], T]) -> list[T]:
        """Run ``step`` on every rank; return the list of every rank's result (in rank order) on every rank.

        Raises:
            RankFailedError: on the ranks whose ``step`` succeeded, when it raised on another rank (a rank whose
                ``step`` raised re-raises its own error).
        """
        if self.world_size == 1:
            return [step()]
        error: Optional[BaseException] = None
        try:
            mine = (True, step())
        except BaseException as caught:
            error = caught
            mine = (False, f"{type(caught).__name__}: {caught}")
        results: list[Any] = [None] * self.world_size
        dist.all_gather_object(results, mine, group=self.group)
        if error is not None:
            raise error
        failed = {rank: value for rank, (ok, value) in enumerate(results) if not ok}
        if failed:
            text = "; ".join(f"rank {rank}: {message}" for rank, message in failed.items())
            raise RankFailedError(f"the sharded reconstruction failed on another rank ({text})")
        return [value for _, value in results]


def _device_kind(device: Optional[str]) -> Optional[str]:
    """The device type a sharded run uses (``cpu`` or ``cuda``); an indexed device is refused."""
    if device is None:
        return None
    chosen = resolve_device(device)
    if chosen.type not in ("cpu", "cuda") or chosen.index is not None:
        raise ValueError(
            f"`device` {device!r} cannot be shared by the ranks of a torchrun launch: pass --device cpu or "
            "--device cuda (each rank then uses cuda:LOCAL_RANK), or leave --device out"
        )
    return chosen.type


def _world_size() -> int:
    """The size of the world this process is in: its process group's, else ``WORLD_SIZE``'s (1 when unset)."""
    if dist.is_available() and dist.is_initialized():
        return dist.get_world_size()
    value = os.environ.get("WORLD_SIZE", "").strip() or "1"
    try:
        return int(value)
    except ValueError:
        raise ValueError(f"environment variable WORLD_SIZE={value!r} is not an integer") from None


@contextmanager
def open_ranks(device: Optional[str]) -> Iterator[Ranks]:
    """The ranks of this run: one process, or the ``torchrun`` world the environment describes.

    Args:
        device: the run's ``--device`` (``None``: CUDA when available, else the CPU). In one process it is
            used as given; a sharded run takes ``cpu`` or ``cuda`` (``cuda:LOCAL_RANK`` on each rank).

    A process group this call creates is destroyed on exit (after a barrier when the ``with`` block succeeds,
    without one when it raises); one the caller created is left as it is.

    Raises:
        ValueError: a sharded run given an indexed device such as ``cuda:1``, or a device it cannot use.

    Example:
        >>> with open_ranks("cpu") as ranks:   # no torchrun variables here: one process
        ...     ranks.world_size, ranks.main_only(lambda: "rank 0's"), ranks.each(lambda: ranks.rank)
        (1, "rank 0's", [0])
    """
    if _world_size() <= 1:
        yield Ranks(DistContext(0, 1, 0, resolve_device(device)))
        return
    context = setup(_device_kind(device))
    group = None
    try:
        group = dist.new_group(backend="gloo", timeout=COORDINATION_TIMEOUT)
        yield Ranks(context, group)
    except BaseException:  # no barrier: another rank may be gone
        if context.owns_group:
            dist.destroy_process_group()
        elif group is not None:
            dist.destroy_process_group(group)
        raise
    dist.destroy_process_group(group)
    teardown(context)


def balanced_shares(costs: Sequence[float], parts: int) -> list[range]:
    """Split ``len(costs)`` items in order into ``parts`` contiguous ranges of about equal total cost.

    Cut ``k`` falls where the running cost is nearest ``k/parts`` of the total (every cost is at least 1,
    so the count of items weighs in too); some ranges may be empty when there are fewer items than parts.

    Args:
        costs: the cost of each item (e.g. pixels × views read), ``>= 0``.
        parts: how many ranges (the world size), ``>= 1``.

    Returns:
        ``parts`` ranges covering ``range(len(costs))`` in order.

    Example:
        >>> balanced_shares([1, 1, 1, 1], 2)
        [range(0, 2), range(2, 4)]
        >>> balanced_shares([4, 1, 1, 1, 1], 2)
        [range(0, 1), range(1, 5)]
        >>> balanced_shares([5], 3)
        [range(0, 0), range(0, 1), range(1, 1)]
    """
    if isinstance(parts, bool) or not isinstance(parts, int) or parts < 1:
        raise ValueError(f"`parts` must be an integer >= 1, got {parts!r}")
    if any(not cost >= 0 for cost in costs):
        raise ValueError(f"`costs` must be numbers >= 0, got {list(costs)[:8]}")
    running = [0.0]
    for cost in costs:
        running.append(running[-1] + max(float(cost), 1.0))
    total = running[-1]
    cuts = [0]
    for k in range(1, parts):
        goal = total * k / parts
        cut = min(range(cuts[-1], len(costs) + 1), key=lambda i: (abs(running[i] - goal), i))
        cuts.append(cut)
    cuts.append(len(costs))
    return [range(start, stop) for start, stop in zip(cuts, cuts[1:])]
