"""The view-weighted variance: the visible-view variance with each seeing source weighted by its match.

A source view that does not see the reference surface (it is occluded there, or shows a highlight the
reference lacks) disagrees with the reference at every hypothesis, including the true one, and so raises
the variance at the true depth as much as anywhere. Classical multi-view stereo keeps the best-matching
views of each sample; :func:`view_weighted_variance_aggregation` does the same softly and with no learned
parameters (one fixed temperature), so weights trained with the (visible-view) variance load unchanged.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Optional

import torch

__all__ = ["VIEW_TEMPERATURE", "view_weighted_variance_aggregation"]

#: ``T`` of ``aggregation="view_weighted_variance"`` (chosen on a validation panel, see
#: ``docs/training-history.md``): a source whose mismatch is the mean of the seeing sources' weighs
#: ``e^(-1/T)`` of a perfect match's (before the renormalisation).
VIEW_TEMPERATURE = 0.5


def _view_weights(errors: torch.Tensor, seen: torch.Tensor, temperature: float) -> tuple[torch.Tensor, torch.Tensor]:
    """``(w (B, V-1, D, H, W), n (B, 1, D, H, W))``: renormalised weights of the seeing sources and their count."""
    tiny = torch.finfo(errors.dtype).tiny
    sees = seen > 0.5
    count = seen.sum(1, keepdim=True)
    seen_errors = torch.where(sees, errors, 0.0)  # unseen sources never enter a division
    mean_error = seen_errors.sum(1, keepdim=True) / count.clamp_min(1.0)
    best = torch.where(sees, errors, torch.inf).amin(1, keepdim=True)
    # the weights are renormalised, so shifting every exponent by the best seeing source's changes nothing,
    # and that source then weighs exp(0) = 1: the sum never underflows, whatever T; 0 <= shifted <= n / T
    shifted = torch.where(sees, seen_errors - torch.where(count > 0.5, best, 0.0), 0.0)
    raw = seen * torch.exp(-shifted / (temperature * mean_error).clamp_min(tiny))
    return raw * (count / raw.sum(1, keepdim=True).clamp_min(tiny)), count


def view_weighted_variance_aggregation(
    ref: torch.Tensor,
    warped: Iterator[tuple[torch.Tensor, torch.Tensor]],
    num_views: int,
    out: Optional[torch.Tensor] = None,
    ref_square: Optional[torch.Tensor] = None,
    temperature: float = VIEW_TEMPERATURE,
) -> torch.Tensor:
    """Per-channel variance over the reference and the seeing source views, each weighted by its match.

    With ``s_v`` whether source ``v`` sees the sample (the hypothesis' point in front of it and inside
    its image), ``n = Σ s_v``, its mismatch ``e_v = mean_c (x_v - x_0)²`` and ``ē = Σ s_v e_v / n``::

        u_v = s_v · exp(-e_v / (T · ē)),     w_v = n · u_v / Σ u_v,     w_0 = 1
        Var = (x_0² + Σ w_v x_v²) / (n + 1) - ((x_0 + Σ w_v x_v) / (n + 1))²      where n >= 1,
        Var = the plain variance (zero-padded samples)                 where n = 0,

    clamped at 0. The weights of the seeing sources sum to their count, so the variance keeps the scale
    of :func:`~mvsblocks.cost.visible_variance_aggregation`, which it equals with one seeing source (hence
    for two views), where every seeing source matches equally, and as ``T → ∞``. The weights depend
    only on ratios of mismatches, so they do not change when the features are scaled.

    Args:
        ref: reference features ``(B, C, 1, H, W)``.
        warped: iterator over ``(volume, seen)`` for each of the ``V - 1`` source views: the warped
            volume ``(B, C, D, H, W)`` and ``seen`` ``(B, 1, D, H, W)`` (bool). All are held at once.
        num_views: ``V``, reference included.
        out: optional ``(B, C, D, H, W)`` buffer (may be a view) that receives the result.
        ref_square: ``ref * ref``, when the caller reuses it across depth chunks.
        temperature: ``T > 0``; smaller values follow the best-matching source more closely (any ``T`` is
            safe: the exponents are taken relative to the best seeing source's).

    Returns:
        The variance volume ``(B, C, D, H, W)`` in the inputs' dtype (the cost volume hands it float32
        samples for half-precision features), differentiable with respect to the features (through the
        weights too; the indicators are not).

    Example:
        >>> ref = torch.zeros(1, 1, 1, 1, 1)
        >>> seen = torch.ones(1, 1, 1, 1, 1, dtype=torch.bool)
        >>> good, occluded = torch.zeros(1, 1, 1, 1, 1), torch.ones(1, 1, 1, 1, 1)
        >>> pairs = [(good, seen), (occluded, seen)]
        >>> round(view_weighted_variance_aggregation(ref, iter(pairs), 3).item(), 4)  # equal weights: 2/9
        0.0118
    """
    if not temperature > 0:
        raise ValueError(f"`temperature` must be > 0, got {temperature!r}")
    volumes, seens = zip(*warped)
    seen = torch.cat([s.to(ref.dtype) for s in seens], 1)
    errors = torch.cat([(volume - ref).square().mean(1, keepdim=True) for volume in volumes], 1)
    weights, count = _view_weights(errors, seen, temperature)
    ref_square = ref * ref if ref_square is None else ref_square
    total, square_sum, weighted, weighted_square = ref, ref_square, ref, ref_square
    for v, volume in enumerate(volumes):  # each square once, for the plain and the weighted sums
        square, weight = volume.square(), weights[:, v : v + 1]
        total, square_sum = total + volume, square_sum + square
        weighted, weighted_square = weighted + weight * volume, weighted_square + weight * square
    plain = square_sum / num_views - (total / num_views).square()
    visible = weighted_square / (count + 1.0) - (weighted / (count + 1.0)).square()
    variance = torch.where(count > 0.5, visible, plain).clamp(min=0.0)
    if out is not None:
        out.copy_(variance)
        return out
    return variance
