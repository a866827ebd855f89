"""Shared helpers for the benchmarks: a DTU-like rig; peak memory and timing come from mvsblocks.profiling.

See :mod:`mvsblocks.profiling` for how peak memory is measured on the CPU and on CUDA.
"""

from __future__ import annotations

import math

import torch

from mvsblocks.profiling import configure_malloc, median_time, peak_memory

__all__ = ["configure_malloc", "dtu_like_projections", "median_time", "mib", "peak_memory"]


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
