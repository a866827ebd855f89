"""Masked smooth-L1 depth loss that is safe on empty masks."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from mvsblocks._checks import check_shape

__all__ = ["masked_smooth_l1"]


def masked_smooth_l1(
    estimate: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, beta: float = 1.0
) -> torch.Tensor:
    """Mean smooth-L1 over the pixels where ``mask > 0.5`` (CasMVSNet's depth loss).

    Equal to ``F.smooth_l1_loss(estimate[mask], target[mask])`` when the mask is non-empty, without a
    host sync. An empty mask gives 0 that still carries a graph to ``estimate`` (never NaN), and
    non-finite values outside the mask do not leak into the loss or its gradient.

    Args:
        estimate: ``(B, H, W)`` predicted depth.
        target: ``(B, H, W)`` ground truth.
        mask: ``(B, H, W)`` bool or float (valid where > 0.5).
        beta: the smooth-L1 threshold.

    Returns:
        A scalar loss.

    Example:
        >>> est = torch.zeros(1, 2, 2, requires_grad=True)
        >>> masked_smooth_l1(est, torch.ones(1, 2, 2), torch.zeros(1, 2, 2)).item()
        0.0
    """
    check_shape(estimate, "estimate", ["*"])
    if estimate.shape != target.shape or estimate.shape != mask.shape:
        raise ValueError(
            f"`estimate` {tuple(estimate.shape)}, `target` {tuple(target.shape)} and `mask` "
            f"{tuple(mask.shape)} must have the same shape (B, H, W)"
        )
    valid = mask > 0.5 if mask.dtype != torch.bool else mask
    diff = torch.where(valid, estimate - torch.where(valid, target, torch.zeros_like(target)), 0.0)
    per_pixel = F.smooth_l1_loss(diff, torch.zeros_like(diff), reduction="none", beta=beta)
    return per_pixel.sum() / valid.sum().clamp(min=1).to(per_pixel.dtype)
