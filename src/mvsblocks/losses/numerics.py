"""Numerics shared by the losses and the metrics: the GT validity mask, the accumulation dtype, scalar checks.

Every loss and metric that takes ``(gt, mask)`` counts a pixel only where :func:`valid_depth_mask` holds,
so a NaN, infinite or non-positive ground-truth depth never enters a reduction (nor its gradient).
Every reduction runs in :func:`accumulation_dtype`: float32 for half-precision inputs, float64 for
float64 inputs, so float16/bfloat16 sums neither overflow nor lose the small terms.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Optional

import torch

__all__ = ["accumulation_dtype", "check_nonnegative", "check_weights", "valid_depth_mask"]


def valid_depth_mask(depth_gt: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """The pixels a depth loss or metric may use: ``mask & isfinite(depth_gt) & (depth_gt > 0)``.

    Args:
        depth_gt: ``(B, H, W)`` (or any shape) ground-truth depth.
        mask: same shape; bool, or numeric (valid where ``> 0.5``; NaN counts as invalid).

    Returns:
        A bool tensor of the same shape.

    Raises:
        ValueError: ``depth_gt`` and ``mask`` differ in shape.

    Example:
        >>> gt = torch.tensor([1.0, float("nan"), -2.0, 0.0, float("inf"), 3.0])
        >>> valid_depth_mask(gt, torch.tensor([1.0, 1.0, 1.0, 1.0, 1.0, 0.0])).tolist()
        [True, False, False, False, False, False]
    """
    if depth_gt.shape != mask.shape:
        raise ValueError(
            f"`mask` must have the shape of the ground-truth depth {tuple(depth_gt.shape)}, got {tuple(mask.shape)}"
        )
    valid = mask if mask.dtype == torch.bool else mask > 0.5
    return valid & torch.isfinite(depth_gt) & (depth_gt > 0)


def accumulation_dtype(*tensors: torch.Tensor) -> torch.dtype:
    """The dtype reductions run in: the promoted floating dtype of ``tensors``, at least float32.

    Example:
        >>> accumulation_dtype(torch.zeros(1, dtype=torch.float16), torch.zeros(1, dtype=torch.bfloat16))
        torch.float32
        >>> accumulation_dtype(torch.zeros(1, dtype=torch.float64), torch.zeros(1))
        torch.float64
    """
    dtype = torch.float32
    for tensor in tensors:
        if tensor.is_floating_point():
            dtype = torch.promote_types(dtype, tensor.dtype)
    return dtype


def check_nonnegative(value: Any, name: str, *, positive: bool = False, optional: bool = False) -> Optional[float]:
    """Return ``value`` as a float after checking it is a finite number ``>= 0`` (``> 0`` if ``positive``).

    ``None`` passes through when ``optional``.

    Raises:
        TypeError: ``value`` is not a real number.
        ValueError: ``value`` is NaN, infinite, negative (or zero when ``positive``).

    Example:
        >>> check_nonnegative(2, "beta")
        2.0
        >>> check_nonnegative(-1.0, "eps")
        Traceback (most recent call last):
        ...
        ValueError: `eps` must be a finite number >= 0, got -1.0
    """
    if value is None and optional:
        return None
    if isinstance(value, torch.Tensor) and value.numel() == 1:
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"`{name}` must be a real number, got {type(value).__name__}")
    bound = "> 0" if positive else ">= 0"
    if not math.isfinite(value) or value < 0 or (positive and value == 0):
        raise ValueError(f"`{name}` must be a finite number {bound}, got {value}")
    return float(value)


def check_weights(weights: Optional[Sequence[Any]], name: str) -> Optional[tuple[float, ...]]:
    """Return ``weights`` as a tuple of floats after checking each is finite and ``>= 0`` (``None`` passes).

    Example:
        >>> check_weights([0.5, 1, 2], "dlossw")
        (0.5, 1.0, 2.0)
        >>> check_weights([1.0, float("nan")], "dlossw")
        Traceback (most recent call last):
        ...
        ValueError: `dlossw[1]` must be a finite number >= 0, got nan
    """
    if weights is None:
        return None
    if isinstance(weights, (str, bytes)) or not isinstance(weights, (Sequence, torch.Tensor)):
        raise TypeError(f"`{name}` must be a sequence of numbers, got {type(weights).__name__}")
    return tuple(check_nonnegative(w, f"{name}[{i}]") for i, w in enumerate(weights))
