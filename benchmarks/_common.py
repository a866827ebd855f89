"""Shared helpers for the benchmarks: peak-memory measurement, timing, a DTU-like rig.

Peak memory on the CPU is the peak resident set size above the level just before the call, sampled
by a background thread. glibc is told to serve every allocation above 64 KiB with mmap and to trim
eagerly, so that freed tensors leave the resident set and two measurements in one process do not see
each other's leftovers. On CUDA the allocator's own peak statistics are used.
"""

from __future__ import annotations

import ctypes
import math
import os
import statistics
import threading
import time
from collections.abc import Callable
from typing import Any

import torch

_PAGE = os.sysconf("SC_PAGE_SIZE")


def configure_malloc() -> None:
    """Make freed memory return to the OS (mmap above 64 KiB, trim at 0)."""
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return
    libc.mallopt(-3, 64 * 1024)  # M_MMAP_THRESHOLD (also disables the dynamic threshold)
    libc.mallopt(-1, 0)  # M_TRIM_THRESHOLD


def _rss() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * _PAGE


def peak_memory(fn: Callable[[], Any], device: str = "cpu") -> tuple[int, Any]:
    """Run ``fn()`` once; return (peak bytes above the starting level, result)."""
    if device.startswith("cuda"):
        torch.cuda.synchronize()
        torch.cuda.empty_cache()
        base = torch.cuda.memory_allocated()
        torch.cuda.reset_peak_memory_stats()
        result = fn()
        torch.cuda.synchronize()
        return torch.cuda.max_memory_allocated() - base, result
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
    """Median wall time of ``repeats`` calls (after the caller's warm-up)."""
    times = []
    for _ in range(repeats):
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        start = time.perf_counter()
        fn()
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def dtu_like_projections(V: int, H: int, W: int, focal: float, device: str = "cpu") -> torch.Tensor:
    """``(1, V, 4, 4)`` projection matrices of V cameras ~7 degrees apart, looking at a point 650 mm away."""
    K = torch.tensor([[focal, 0, (W - 1) / 2], [0, focal, (H - 1) / 2], [0, 0, 1.0]])
    mats = []
    for v in range(V):
        angle = math.radians(7.0) * ((v + 1) // 2) * (1 if v % 2 else -1)
        c, s = math.cos(angle), math.sin(angle)
        R = torch.tensor([[c, 0, -s], [0, 1, 0], [s, 0, c]])
        target = torch.tensor([0.0, 0.0, 650.0])
        t = target - R @ target  # rotate about the target so it stays centred
        E = torch.eye(4)
        E[:3, :3], E[:3, 3] = R, t
        P = torch.eye(4)
        P[:3, :4] = K @ E[:3, :4]
        mats.append(P)
    return torch.stack(mats)[None].to(device)


def mib(n: int) -> str:
    return f"{n / 2**20:8.1f} MiB"
