"""Depth-map and depth-range metrics over a validity mask (empty masks give NaN-free zeros/counts)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import torch

__all__ = ["DepthErrors", "RangeStats", "depth_errors", "range_stats"]


class DepthErrors(NamedTuple):
    """Errors of a depth map in scene units over the valid pixels.

    Attributes:
        mae: mean absolute error.
        rmse: root mean square error.
        median: median absolute error.
        within: fraction of valid pixels within each threshold, in the order given.
        thresholds: the thresholds.
        count: number of valid pixels.
    """

    mae: float
    rmse: float
    median: float
    within: tuple[float, ...]
    thresholds: tuple[float, ...]
    count: int


def _valid(estimate: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    if estimate.shape != target.shape or estimate.shape != mask.shape:
        raise ValueError(
            f"`estimate` {tuple(estimate.shape)}, `target` {tuple(target.shape)} and `mask` {tuple(mask.shape)} "
            "must have the same shape"
        )
    valid = (mask > 0.5) if mask.dtype != torch.bool else mask
    return valid & torch.isfinite(estimate) & torch.isfinite(target)


def depth_errors(
    estimate: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, thresholds: Sequence[float] = (1.0, 2.0, 4.0)
) -> DepthErrors:
    """MAE, RMSE, median and threshold accuracies of ``estimate`` against ``target`` where ``mask``.

    Example:
        >>> e = depth_errors(torch.tensor([1.0, 2.0, 5.0]), torch.tensor([1.0, 3.0, 1.0]), torch.ones(3))
        >>> round(e.mae, 3), e.within
        (1.667, (0.6666666865348816, 0.6666666865348816, 1.0))
    """
    valid = _valid(estimate, target, mask)
    err = (estimate - target)[valid].abs().double()
    if err.numel() == 0:
        return DepthErrors(0.0, 0.0, 0.0, tuple(0.0 for _ in thresholds), tuple(thresholds), 0)
    within = tuple(float((err <= t).float().mean()) for t in thresholds)
    return DepthErrors(
        float(err.mean()),
        float(err.square().mean().sqrt()),
        float(err.median()),
        within,
        tuple(thresholds),
        err.numel(),
    )


class RangeStats(NamedTuple):
    """How well per-pixel ranges ``[lo, hi]`` cover the ground truth.

    Attributes:
        coverage: fraction of valid pixels with ``lo <= gt <= hi``.
        mean_length: mean ``hi - lo`` over the valid pixels.
        count: number of valid pixels.
    """

    coverage: float
    mean_length: float
    count: int


def range_stats(lo: torch.Tensor, hi: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> RangeStats:
    """Coverage and mean length of the ranges ``[lo, hi]`` ``(B, H, W)`` over ``mask``.

    Example:
        >>> range_stats(torch.zeros(1, 2), torch.ones(1, 2), torch.tensor([[0.5, 2.0]]), torch.ones(1, 2))
        RangeStats(coverage=0.5, mean_length=1.0, count=2)
    """
    valid = _valid(lo, target, mask) & torch.isfinite(hi)
    if not bool(valid.any()):
        return RangeStats(0.0, 0.0, 0)
    gt = target[valid]
    covered = (lo[valid] <= gt) & (gt <= hi[valid])
    return RangeStats(float(covered.float().mean()), float((hi - lo)[valid].double().mean()), int(valid.sum()))
