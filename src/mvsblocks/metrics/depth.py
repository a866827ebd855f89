"""Depth-map and depth-range metrics over a validity mask.

Conventions (one rule for every metric):

- A pixel is **valid** where the mask holds and the ground truth is finite and ``> 0``
  (:func:`~mvsblocks.losses.numerics.valid_depth_mask`); ``count`` is the number of valid pixels.
- A **non-finite prediction** at a valid pixel (a NaN or ±inf depth, or a NaN/±inf ``lo``/``hi``) is an
  error larger than every threshold: its absolute error is ``+inf``. It is counted in ``nonfinite``,
  it is a miss for every ``within`` fraction and never "covers" the ground truth, and it makes the
  "lower is better" averages (``mae``, ``rmse``, ``mean_length``) ``+inf``; ``median`` is the median
  with those ``+inf`` errors included. The ``finite_*`` fields give the same averages over the finite
  predictions only, for diagnosis (NaN when no prediction is finite, e.g. an all-NaN map).
- **Undefined is not perfect**: an average or a share over no pixel is NaN, never 0 (no valid pixel
  gives NaN everywhere and ``count = 0``). NaN always means "undefined"; an error is ``+inf``.
- Everything is computed in float64, so float16/bfloat16 maps give exact counts and accurate means.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import torch

from mvsblocks.losses.numerics import valid_depth_mask

__all__ = ["DepthErrors", "RangeStats", "depth_errors", "range_stats"]


class DepthErrors(NamedTuple):
    """Errors of a depth map in scene units over the valid pixels (see the module's conventions).

    Attributes:
        mae: mean absolute error (``+inf`` if ``nonfinite > 0``).
        rmse: root mean square error (``+inf`` if ``nonfinite > 0``).
        median: median absolute error, non-finite predictions counting as ``+inf``.
        within: fraction of the valid pixels within each threshold, in the order given (non-finite
            predictions are misses).
        thresholds: the thresholds.
        count: number of valid pixels (finite, positive GT inside the mask), non-finite predictions included.
        nonfinite: how many of them have a NaN or ±inf prediction.
        finite_mae: MAE over the ``count - nonfinite`` finite predictions (NaN if none).
        finite_rmse: RMSE over the finite predictions (NaN if none).
    """

    mae: float
    rmse: float
    median: float
    within: tuple[float, ...]
    thresholds: tuple[float, ...]
    count: int
    nonfinite: int = 0
    finite_mae: float = math.nan
    finite_rmse: float = math.nan


def _check_same_shape(names: Sequence[str], *tensors: torch.Tensor) -> None:
    for name, tensor in zip(names, tensors):
        if not isinstance(tensor, torch.Tensor):
            raise TypeError(f"`{name}` must be a torch.Tensor, got {type(tensor).__name__}")
    shapes = [tuple(t.shape) for t in tensors]
    if any(shape != shapes[0] for shape in shapes):
        listed = ", ".join(f"`{n}` {s}" for n, s in zip(names, shapes))
        raise ValueError(f"{listed} must have the same shape")


def _check_thresholds(thresholds: Sequence[float]) -> tuple[float, ...]:
    values = tuple(float(t) for t in thresholds)
    for i, t in enumerate(values):
        if math.isnan(t) or t < 0:
            raise ValueError(f"`thresholds[{i}]` must be a number >= 0, got {t}")
    return values


def _mean(values: torch.Tensor) -> float:
    """The mean; NaN for no value (undefined, not 0)."""
    return float(values.mean()) if values.numel() else math.nan


def depth_errors(
    estimate: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, thresholds: Sequence[float] = (1.0, 2.0, 4.0)
) -> DepthErrors:
    """MAE, RMSE, median and threshold accuracies of ``estimate`` against ``target`` where valid.

    Args:
        estimate: predicted depth, any shape (e.g. ``(B, H, W)``).
        target: ground truth of the same shape.
        mask: bool or numeric mask of the same shape (valid where ``> 0.5``).
        thresholds: absolute-error thresholds (numbers ``>= 0``) for the ``within`` fractions.

    Returns:
        :class:`DepthErrors`, following the module's conventions for non-finite predictions.

    Example:
        >>> e = depth_errors(torch.tensor([1.0, 2.0, 5.0]), torch.tensor([1.0, 3.0, 1.0]), torch.ones(3))
        >>> round(e.mae, 3), e.within
        (1.667, (0.6666666666666666, 0.6666666666666666, 1.0))
        >>> e = depth_errors(torch.tensor([1.0, float("nan")]), torch.tensor([1.0, 3.0]), torch.ones(2))
        >>> e.mae, e.within, e.count, e.nonfinite, e.finite_mae
        (inf, (0.5, 0.5, 0.5), 2, 1, 0.0)
        >>> depth_errors(torch.tensor([float("nan")]), torch.ones(1), torch.ones(1)).finite_mae  # no finite one
        nan
        >>> depth_errors(torch.ones(2), torch.zeros(2), torch.ones(2)).mae  # no valid pixel: undefined
        nan
    """
    _check_same_shape(("estimate", "target", "mask"), estimate, target, mask)
    thresholds = _check_thresholds(thresholds)
    valid = valid_depth_mask(target, mask)
    est, gt = estimate[valid].double(), target[valid].double()
    count = est.numel()
    if count == 0:
        return DepthErrors(math.nan, math.nan, math.nan, tuple(math.nan for _ in thresholds), thresholds, 0)
    finite = torch.isfinite(est)
    err = torch.where(finite, (est - gt).abs(), torch.full_like(est, math.inf))
    finite_err = err[finite]
    return DepthErrors(
        mae=float(err.mean()),
        rmse=float(err.square().mean().sqrt()),
        median=float(err.median()),
        within=tuple(int((err <= t).sum()) / count for t in thresholds),
        thresholds=thresholds,
        count=count,
        nonfinite=count - finite_err.numel(),
        finite_mae=_mean(finite_err),
        finite_rmse=math.sqrt(_mean(finite_err.square())),
    )


class RangeStats(NamedTuple):
    """How well per-pixel ranges ``[lo, hi]`` cover the ground truth (see the module's conventions).

    Attributes:
        coverage: fraction of valid pixels with finite ``lo <= gt <= hi`` (NaN without a valid pixel).
        mean_length: mean ``max(hi - lo, 0)`` over the valid pixels (an inverted range is empty);
            ``+inf`` if ``nonfinite > 0``, NaN without a valid pixel.
        count: number of valid pixels (finite, positive GT inside the mask).
        nonfinite: how many of them have a NaN or ±inf ``lo`` or ``hi``.
        finite_mean_length: mean length over the pixels whose bounds are both finite (NaN if none).
    """

    coverage: float
    mean_length: float
    count: int
    nonfinite: int = 0
    finite_mean_length: float = math.nan


def range_stats(lo: torch.Tensor, hi: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> RangeStats:
    """Coverage and mean length of the ranges ``[lo, hi]`` ``(B, H, W)`` over the valid pixels.

    A range with a non-finite bound never covers and has infinite length; an inverted range
    (``lo > hi``) covers nothing and has length 0.

    Example:
        >>> range_stats(torch.zeros(1, 2), torch.ones(1, 2), torch.tensor([[0.5, 2.0]]), torch.ones(1, 2))
        RangeStats(coverage=0.5, mean_length=1.0, count=2, nonfinite=0, finite_mean_length=1.0)
        >>> range_stats(torch.tensor([-float("inf")]), torch.tensor([float("inf")]), torch.ones(1), torch.ones(1))
        RangeStats(coverage=0.0, mean_length=inf, count=1, nonfinite=1, finite_mean_length=nan)
    """
    _check_same_shape(("lo", "hi", "target", "mask"), lo, hi, target, mask)
    valid = valid_depth_mask(target, mask)
    low, high, gt = lo[valid].double(), hi[valid].double(), target[valid].double()
    count = gt.numel()
    if count == 0:
        return RangeStats(math.nan, math.nan, 0)
    finite = torch.isfinite(low) & torch.isfinite(high)
    covered = finite & (low <= gt) & (gt <= high)
    length = torch.where(finite, (high - low).clamp(min=0), torch.full_like(gt, math.inf))
    return RangeStats(
        coverage=int(covered.sum()) / count,
        mean_length=float(length.mean()),
        count=count,
        nonfinite=count - int(finite.sum()),
        finite_mean_length=_mean(length[finite]),
    )
