"""Items of a deterministic dataset kept in memory across epochs, up to a byte budget.

A :class:`CachedDataset` wraps a dataset whose item ``i`` is always the same (e.g.
:class:`~mvsblocks.synthetic.SyntheticMVSDataset`, item ``i`` depends only on ``(seed, i)``): the first read
of an item renders it and stores a copy in an :class:`ItemCache`, later reads return a copy of that, so
each index is rendered once and every read is equal (``torch.equal``) to a fresh one. Items are nested
dicts, lists and tuples of tensors (other leaves are kept as they are).

The budget is a hard cap: an item that would not fit is not stored (it is rendered again when read), so
the cache never grows past ``budget_bytes``, whatever the dataset's length. Its cost is the items'
tensor bytes, e.g. about 0.91 MiB for a 3-view 128x160 synthetic item with 192 planes
(:func:`item_nbytes`).

DataLoader workers: a worker reads the items cached in the main process (a forked copy of them) but stores
none (they would be lost with the worker); :meth:`CachedDataset.filling` iterates a DataLoader with workers
and stores the items of each batch in the main process instead. A pickled cache (``spawn`` workers)
travels empty.

Example:
    >>> from mvsblocks.synthetic import SyntheticMVSDataset
    >>> data = SyntheticMVSDataset(2, seed=0, num_views=2, height=32, width=64, num_depth=8)
    >>> cached = CachedDataset(data, ItemCache(budget_bytes=2**20))
    >>> torch.equal(cached[1]["imgs"], data[1]["imgs"]), cached.is_cached(1), cached.is_cached(0)
    (True, True, False)
    >>> torch.equal(cached[1]["imgs"], data[1]["imgs"]), len(cached.cache), cached.cache.nbytes
    (True, 1, 71456)
"""

from __future__ import annotations

import operator
from collections.abc import Hashable, Iterable, Iterator, Mapping, Sequence
from typing import Any, Optional

import torch
from torch.utils.data import Dataset, get_worker_info

__all__ = ["CachedDataset", "ItemCache", "copy_item", "item_nbytes", "split_batch"]


def item_nbytes(item: Any) -> int:
    """The bytes of the tensors in ``item`` (nested dicts, lists and tuples).

    Example:
        >>> item_nbytes({"a": torch.zeros(2, 3), "b": [torch.zeros(4, dtype=torch.uint8), "text"]})
        28
    """
    if isinstance(item, torch.Tensor):
        return item.numel() * item.element_size()
    if isinstance(item, Mapping):
        return sum(item_nbytes(v) for v in item.values())
    if isinstance(item, (list, tuple)):
        return sum(item_nbytes(v) for v in item)
    return 0


def copy_item(item: Any) -> Any:
    """A copy of ``item`` that shares no tensor memory with it (dicts, lists and tuples rebuilt)."""
    if isinstance(item, torch.Tensor):
        return item.clone()
    if isinstance(item, Mapping):
        return {k: copy_item(v) for k, v in item.items()}
    if isinstance(item, tuple):
        return tuple(copy_item(v) for v in item)
    if isinstance(item, list):
        return [copy_item(v) for v in item]
    return item


def split_batch(batch: Any, size: int) -> Optional[list[Any]]:
    """The ``size`` items of a default-collated batch of tensors (views into it), or ``None`` if not one.

    Example:
        >>> items = split_batch({"x": torch.arange(6).reshape(2, 3)}, 2)
        >>> items[1]["x"].tolist()
        [3, 4, 5]
    """

    def take(value: Any, k: int) -> Any:
        if isinstance(value, torch.Tensor):
            if value.dim() == 0 or value.shape[0] != size:
                raise ValueError("not a batch")
            return value[k]
        if isinstance(value, Mapping):
            return {key: take(v, k) for key, v in value.items()}
        raise ValueError("not a batch of tensors")

    try:
        return [take(batch, k) for k in range(size)]
    except ValueError:
        return None


class ItemCache:
    """Items by key, in memory, up to ``budget_bytes`` (the tensor bytes of the items stored).

    Args:
        budget_bytes: the most bytes held; an item that would exceed it is not stored.

    Attributes:
        nbytes: the bytes held now.
    """

    def __init__(self, budget_bytes: int) -> None:
        if isinstance(budget_bytes, bool) or not isinstance(budget_bytes, int) or budget_bytes < 0:
            raise ValueError(f"`budget_bytes` must be an integer >= 0, got {budget_bytes!r}")
        self.budget_bytes = budget_bytes
        self.nbytes = 0
        self._items: dict[Hashable, Any] = {}

    def __len__(self) -> int:
        return len(self._items)

    def __contains__(self, key: Hashable) -> bool:
        return key in self._items

    def get(self, key: Hashable) -> Optional[Any]:
        """A copy of the item stored under ``key`` (the caller may change it), or ``None``."""
        item = self._items.get(key)
        return None if item is None else copy_item(item)

    def put(self, key: Hashable, item: Any) -> bool:
        """Store a copy of ``item`` under ``key`` if it is new and fits; returns whether ``key`` is held."""
        if key in self._items:
            return True
        size = item_nbytes(item)
        if self.nbytes + size > self.budget_bytes:
            return False
        self._items[key] = copy_item(item)
        self.nbytes += size
        return True

    def __getstate__(self) -> dict[str, Any]:
        # a pickled cache (spawned DataLoader workers) travels empty: the items stay in this process
        return {"budget_bytes": self.budget_bytes, "nbytes": 0, "_items": {}}


class CachedDataset(Dataset):
    """``dataset`` whose items are stored in ``cache`` when first read (see the module docstring).

    Args:
        dataset: a map-style dataset whose item ``i`` never changes.
        cache: where the items go (several datasets may share one, under different ``name``s).
        name: this dataset's part of the cache keys, ``(name, index)``.
    """

    def __init__(self, dataset: Dataset, cache: ItemCache, name: str = "") -> None:
        self.dataset, self.cache, self.name = dataset, cache, name

    def __len__(self) -> int:
        return len(self.dataset)  # type: ignore[arg-type]

    def _key(self, index: int) -> tuple[str, int]:
        index = operator.index(index)
        return self.name, index + len(self) if index < 0 else index

    def is_cached(self, index: int) -> bool:
        """Whether item ``index`` is stored."""
        return self._key(index) in self.cache

    def holds(self, indices: Iterable[int]) -> bool:
        """Whether every item of ``indices`` is stored (reading them renders nothing)."""
        return all(self._key(i) in self.cache for i in indices)

    def __getitem__(self, index: int) -> Any:
        key = self._key(index)
        item = self.cache.get(key)
        if item is not None:
            return item
        item = self.dataset[index]
        if get_worker_info() is None:  # a worker's copy of the cache dies with it
            self.cache.put(key, item)
        return item

    def filling(self, loader: Iterable[Any], batches: Iterable[Sequence[int]]) -> Iterator[Any]:
        """The batches of ``loader`` (over this dataset, with workers), storing each one's items here.

        Args:
            loader: e.g. a :class:`~torch.utils.data.DataLoader` with ``num_workers > 0``.
            batches: the indices of each of its batches, in order (e.g. its ``batch_sampler``).
        """
        for indices, batch in zip(batches, loader):
            indices = list(indices)
            new = [k for k, index in enumerate(indices) if not self.is_cached(index)]
            items = split_batch(batch, len(indices)) if new else None
            for k in new if items is not None else ():
                if not self.cache.put(self._key(indices[k]), items[k]):
                    break  # full
            yield batch
