"""Wall time and peak memory of a call, for the benchmarks and ``mvsblocks study``.

Peak memory on the CPU is the peak resident set size above the level just before the call, sampled by a
background thread every 0.5 ms. Before the call, glibc is asked to return every free page of its heaps to
the OS (``malloc_trim(0)``), so memory that earlier work freed but kept resident cannot hide the call's
allocations (without it, an 8 MiB tensor after a few freed ones measured 0 MiB). :func:`configure_malloc`
also tells glibc to serve every allocation above 64 KiB with mmap and to trim eagerly; it changes the
whole process, so only benchmark-like programs call it. On CUDA the allocator's own peak statistics are
used.

Example:
    >>> import torch
    >>> peak, value = peak_memory(lambda: torch.ones(1024, 1024).sum())
    >>> float(value), peak >= 0
    (1048576.0, True)
    >>> median_time(lambda: None, repeats=3) >= 0
    True
"""

from __future__ import annotations

import ctypes
import functools
import os
import statistics
import threading
import time
from collections.abc import Callable
from typing import Any, Optional

import torch

__all__ = ["configure_malloc", "median_time", "peak_memory", "release_free_memory"]

_PAGE = os.sysconf("SC_PAGE_SIZE")


def configure_malloc() -> None:
    """Make freed memory return to the OS (mmap above 64 KiB, trim at 0); a no-op without glibc."""
    libc = _libc()
    if libc is None:
        return
    libc.mallopt(-3, 64 * 1024)  # M_MMAP_THRESHOLD (also disables the dynamic threshold)
    libc.mallopt(-1, 0)  # M_TRIM_THRESHOLD


@functools.lru_cache(maxsize=1)
def _libc() -> Optional[ctypes.CDLL]:
    try:
        return ctypes.CDLL("libc.so.6")
    except OSError:  # not glibc
        return None


def release_free_memory() -> None:
    """Return the free pages of glibc's heaps to the OS (``malloc_trim(0)``); a no-op without glibc."""
    libc = _libc()
    if libc is not None and hasattr(libc, "malloc_trim"):
        libc.malloc_trim(0)


def _rss() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * _PAGE


def _synchronize(device: str) -> None:
    if str(device).startswith("cuda"):
        torch.cuda.synchronize()


def peak_memory(fn: Callable[[], Any], device: str = "cpu") -> tuple[int, Any]:
    """Run ``fn()`` once; return ``(peak bytes above the starting level, fn's result)``."""
    if str(device).startswith("cuda"):
        torch.cuda.synchronize()
        torch.cuda.empty_cache()
        base = torch.cuda.memory_allocated()
        torch.cuda.reset_peak_memory_stats()
        result = fn()
        torch.cuda.synchronize()
        return torch.cuda.max_memory_allocated() - base, result
    release_free_memory()
    base = _rss()
    peak = [base]
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            peak[0] = max(peak[0], _rss())
            time.sleep(0.0005)

    thread = threading.Thread(target=sample, daemon=True)
    thread.start()
    try:
        result = fn()
    finally:
        done.set()
        thread.join()
    peak[0] = max(peak[0], _rss())
    return peak[0] - base, result


def median_time(fn: Callable[[], Any], repeats: int, device: str = "cpu") -> float:
    """Median wall time in seconds of ``repeats`` calls of ``fn`` (warm it up first)."""
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise ValueError(f"`repeats` must be an integer >= 1, got {repeats!r}")
    times = []
    for _ in range(repeats):
        _synchronize(device)
        start = time.perf_counter()
        fn()
        _synchronize(device)
        times.append(time.perf_counter() - start)
    return statistics.median(times)
