"""Aggregation of warped source volumes with the reference features, one source view at a time.

Each aggregator consumes an iterator of warped source volumes ``(B, C, d, H, W)`` (a depth chunk) and the
reference features ``(B, C, 1, H, W)`` broadcast over depth, so neither all ``V`` warped volumes nor a
``D``-times repeated reference are ever materialised.

With ``inplace=True`` (used when autograd is off) the warped volumes are consumed in place and the
result is written into ``out``; otherwise every operation is out-of-place and differentiable. (In
training the cost volume builds the variance with :class:`mvsblocks.cost.variance_function.VarianceCostFunction`, which
reproduces the out-of-place formula in place and differentiates it by hand.)
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Optional

import torch
from einops import reduce

__all__ = ["groupwise_correlation", "variance_aggregation", "visible_variance_aggregation"]


def variance_aggregation(
    ref: torch.Tensor,
    warped: Iterator[torch.Tensor],
    num_views: int,
    out: Optional[torch.Tensor] = None,
    inplace: bool = False,
    ref_square: Optional[torch.Tensor] = None,
) -> torch.Tensor:
    """Per-channel variance over the reference and the warped source views (MVSNet's cost metric).

    ``Var = Σ x² / V - (Σ x / V)²``, clamped at 0 so that rounding never makes it negative.

    Args:
        ref: reference features ``(B, C, 1, H, W)``.
        warped: iterator over the ``V - 1`` warped source volumes ``(B, C, D, H, W)``.
        num_views: ``V``, reference included.
        out: optional ``(B, C, D, H, W)`` buffer (may be a view) that receives the result.
        inplace: consume the warped volumes in place (only when autograd is off).
        ref_square: ``ref * ref``, when the caller reuses it across depth chunks.

    Returns:
        The variance volume ``(B, C, D, H, W)``.
    """
    first = next(warped)
    if inplace:
        square_sum = torch.mul(first, first, out=out) if out is not None else first * first
        square_sum += ref * ref if ref_square is None else ref_square
        total = first.add_(ref)
        for volume in warped:
            total += volume
            square_sum.addcmul_(volume, volume)  # one pass: square and accumulate
        # Σx²/V - (Σx/V)² = (Σx² - (Σx)²/V) / V, in two passes over the volume
        variance = square_sum.addcmul_(total, total, value=-1.0 / num_views).div_(num_views)
        return variance.clamp_(min=0.0)
    total = ref + first
    square_sum = ref.square() + first.square()
    for volume in warped:
        total = total + volume
        square_sum = square_sum + volume.square()
    variance = (square_sum / num_views - (total / num_views).square()).clamp(min=0.0)
    if out is not None:
        out.copy_(variance)
        return out
    return variance


def visible_variance_aggregation(
    ref: torch.Tensor,
    warped: Iterator[tuple[torch.Tensor, torch.Tensor]],
    num_views: int,
    out: Optional[torch.Tensor] = None,
    inplace: bool = False,
    ref_square: Optional[torch.Tensor] = None,
) -> torch.Tensor:
    """Per-channel variance over the reference and the source views that see each sample.

    A source view sees the sample of a hypothesis when the hypothesis' point lies in front of it and
    projects inside its image. With ``w_v`` that indicator (``w_0 = 1`` for the reference) and
    ``n = Σ w_v``::

        Var = Σ w_v x_v² / n - (Σ w_v x_v / n)²        where n >= 2,
        Var = the plain variance (zero-padded samples)  where no source view sees the sample (n = 1),

    clamped at 0. Unlike the plain variance, zero padding never enters a sample that some source view
    sees, so pixels near the image border of a wide-baseline source are scored by the views that see
    them. With two views, or where every source view sees every sample, it equals the plain variance.

    Args:
        ref: reference features ``(B, C, 1, H, W)``.
        warped: iterator over ``(volume, seen)`` for each of the ``V - 1`` source views: the warped
            volume ``(B, C, D, H, W)`` and ``seen`` ``(B, 1, D, H, W)`` (bool).
        num_views: ``V``, reference included.
        out: optional ``(B, C, D, H, W)`` buffer (may be a view) that receives the result.
        inplace: accumulate in place (only when autograd is off; the warped volumes are left as they are).
        ref_square: ``ref * ref``, when the caller reuses it across depth chunks.

    Returns:
        The variance volume ``(B, C, D, H, W)``; differentiable with respect to the features (the
        indicators are not).

    Example:
        >>> ref = torch.ones(1, 2, 1, 3, 4)
        >>> seen = torch.ones(1, 1, 1, 3, 4, dtype=torch.bool)
        >>> unseen = torch.zeros_like(seen)
        >>> pairs = iter([(torch.ones(1, 2, 1, 3, 4), seen), (torch.zeros(1, 2, 1, 3, 4), unseen)])
        >>> visible_variance_aggregation(ref, pairs, 3).abs().max().item()  # the unseen view is left out
        0.0
    """
    ref_square = ref * ref if ref_square is None else ref_square
    if inplace:
        return _visible_variance_inplace(ref, ref_square, warped, num_views, out)
    total = square_sum = seen_total = seen_square_sum = None
    count = ref.new_ones(())
    for volume, seen in warped:
        weight = seen.to(volume.dtype)
        masked = volume * weight
        if total is None:
            total, square_sum = ref + volume, ref_square + volume.square()
            seen_total, seen_square_sum = ref + masked, ref_square + masked * volume
        else:
            total, square_sum = total + volume, square_sum + volume.square()
            seen_total, seen_square_sum = seen_total + masked, seen_square_sum + masked * volume
        count = count + weight
    assert total is not None  # num_views >= 2 is validated by the caller
    plain = square_sum / num_views - (total / num_views).square()
    visible = seen_square_sum / count - (seen_total / count).square()
    variance = torch.where(count > 1.5, visible, plain).clamp(min=0.0)
    if out is not None:
        out.copy_(variance)
        return out
    return variance


def _visible_variance_inplace(
    ref: torch.Tensor,
    ref_square: torch.Tensor,
    warped: Iterator[tuple[torch.Tensor, torch.Tensor]],
    num_views: int,
    out: Optional[torch.Tensor],
) -> torch.Tensor:
    """:func:`visible_variance_aggregation` with autograd off: five accumulators, updated in place."""
    volume, seen = next(warped)
    count = seen.to(volume.dtype)
    square = volume * volume
    square_sum, seen_square_sum = square + ref_square, torch.addcmul(ref_square, square, count)
    total, seen_total = volume + ref, torch.addcmul(ref.expand_as(volume), volume, count)
    count += 1.0
    for volume, seen in warped:
        weight = seen.to(volume.dtype)
        torch.mul(volume, volume, out=square)
        square_sum += square
        seen_square_sum.addcmul_(square, weight)
        total += volume
        seen_total.addcmul_(volume, weight)
        count += weight
    plain = square_sum.addcmul_(total, total, value=-1.0 / num_views).div_(num_views)
    visible = seen_square_sum.div_(count).sub_(seen_total.div_(count).square_())
    if out is None:
        return torch.where(count > 1.5, visible, plain).clamp_(min=0.0)
    return torch.where(count > 1.5, visible, plain, out=out).clamp_(min=0.0)


def groupwise_correlation(
    ref: torch.Tensor,
    warped: Iterator[torch.Tensor],
    num_views: int,
    groups: int,
    out: Optional[torch.Tensor] = None,
    inplace: bool = False,
) -> torch.Tensor:
    """Group-wise correlation (GwcNet), averaged over the source views.

    The ``C`` channels are split into ``G`` groups; each group's cost is the mean over its channels of
    ``ref * warped``. The result is averaged over the ``V - 1`` source views.

    Args:
        ref: reference features ``(B, C, 1, H, W)``.
        warped: iterator over the warped source volumes ``(B, C, D, H, W)``.
        num_views: ``V``, reference included.
        groups: ``G``; must divide ``C``.
        out: optional ``(B, G, D, H, W)`` buffer that receives the result.
        inplace: consume the warped volumes in place (only when autograd is off).

    Returns:
        The correlation volume ``(B, G, D, H, W)``.
    """
    total: Optional[torch.Tensor] = None
    for volume in warped:
        product = volume.mul_(ref) if inplace else volume * ref
        corr = reduce(product, "b (g c) d h w -> b g d h w", "mean", g=groups)
        if total is None:
            total = corr
        elif inplace:
            total += corr
        else:
            total = total + corr
    assert total is not None  # num_views >= 2 is validated by the caller
    result = total.div_(num_views - 1) if inplace else total / (num_views - 1)
    if out is not None:
        out.copy_(result)
        return out
    return result
