"""A confidence that knows its range: pixels at the ends of the depth sweep are not trusted.

A soft-argmin depth whose probability piles up at the first or last hypothesis, or that sits at a bound of
the range, is a guess, not a match: the true depth is most likely outside the range. The network's
photometric confidence can still be high there (all the mass sits on the end planes), and fusion would
keep such pixels as false walls at the range limit. :func:`range_aware_confidence` zeroes the confidence of

- every pixel whose stage-1 expected plane index lies within one plane of either end (``< 1`` or
  ``> D − 2``), when the stage-1 probability is given;
- every pixel whose final depth lies within one sweep plane of a bound (at or below the second plane, at
  or above the last but one), or outside the sweep.

Convention:
    ``depth (H, W)``, ``confidence (H, W)``, ``planes (D,)`` increasing (the first stage's hypotheses,
    any spacing), ``probability (D, h, w)`` summing to 1 over ``D`` at any resolution (nearest-upsampled to
    ``(H, W)``).
"""

from __future__ import annotations

from typing import Optional

import torch
import torch.nn.functional as F

from mvsblocks.validation import check_shape

__all__ = ["at_range_bounds", "edge_of_sweep", "range_aware_confidence"]


def at_range_bounds(depth: torch.Tensor, planes: torch.Tensor) -> torch.Tensor:
    """``(H, W)`` bool: the depth lies within one plane of either end of ``planes (D,)``, or outside them.

    Example:
        >>> planes = torch.tensor([1.0, 2.0, 3.0, 4.0, 5.0])
        >>> at_range_bounds(torch.tensor([[1.5, 2.5, 4.5, 9.0]]), planes).tolist()
        [[True, False, True, True]]
    """
    check_shape(planes, "planes", ["D"])
    if planes.shape[0] < 3:
        return torch.zeros_like(depth, dtype=torch.bool)
    lo, hi = planes[1].to(depth.dtype), planes[-2].to(depth.dtype)
    return ~((depth > lo) & (depth < hi))


def edge_of_sweep(probability: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """``(H, W)`` bool: the expected plane index of ``probability (D, h, w)`` is below 1 or above ``D − 2``.

    Example:
        >>> p = torch.zeros(4, 1, 2); p[0, 0, 0] = 1.0; p[1, 0, 1] = 0.5; p[2, 0, 1] = 0.5
        >>> edge_of_sweep(p, (1, 2)).tolist()
        [[True, False]]
    """
    check_shape(probability, "probability", ["D", "h", "w"])
    D = probability.shape[0]
    index = torch.arange(D, dtype=probability.dtype, device=probability.device).view(D, 1, 1)
    expected = (probability * index).sum(0)
    edge = ((expected < 1) | (expected > D - 2)).to(torch.float32)
    return F.interpolate(edge[None, None], size=size, mode="nearest")[0, 0] > 0.5


def range_aware_confidence(
    confidence: torch.Tensor,
    depth: torch.Tensor,
    planes: torch.Tensor,
    probability: Optional[torch.Tensor] = None,
) -> torch.Tensor:
    """``confidence (H, W)`` with 0 where the depth is at the ends of the sweep (see the module).

    Args:
        confidence: ``(H, W)`` in ``[0, 1]``.
        depth: ``(H, W)`` the estimated depth.
        planes: ``(D,)`` the first stage's hypotheses.
        probability: optional ``(D, h, w)`` first-stage probability volume.

    Example:
        >>> planes = torch.linspace(1.0, 5.0, 5)
        >>> range_aware_confidence(torch.ones(1, 3), torch.tensor([[1.2, 3.0, 5.0]]), planes).tolist()
        [[0.0, 1.0, 0.0]]
    """
    check_shape(depth, "depth", ["H", "W"])
    check_shape(confidence, "confidence", [str(s) for s in depth.shape])
    unreliable = at_range_bounds(depth, planes.to(depth.device))
    if probability is not None:
        unreliable |= edge_of_sweep(probability.to(depth.device), tuple(depth.shape))
    return torch.where(unreliable, torch.zeros_like(confidence), confidence)
