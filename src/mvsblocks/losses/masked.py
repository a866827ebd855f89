"""Masked smooth-L1 depth loss that is safe on empty masks, invalid ground truth and half precision.

Errors are in depth units by default; a per-pixel ``scale`` (e.g. the depth change of one pixel of
reprojection, :func:`mvsblocks.metrics.tolerance_ms`) measures them in that unit instead.
"""

from __future__ import annotations

from typing import Optional

import torch
import torch.nn.functional as F

from mvsblocks.losses.numerics import accumulation_dtype, check_nonnegative, valid_depth_mask
from mvsblocks.validation import check_floating, check_real, check_shape

__all__ = ["masked_smooth_l1"]


def masked_smooth_l1(
    estimate: torch.Tensor,
    target: torch.Tensor,
    mask: torch.Tensor,
    beta: float = 1.0,
    scale: Optional[torch.Tensor] = None,
) -> torch.Tensor:
    """Mean smooth-L1 over the valid pixels (CasMVSNet's depth loss), optionally of the error over a per-pixel unit.

    A pixel is valid where ``mask > 0.5`` and the ground truth is finite and ``> 0``
    (:func:`~mvsblocks.losses.numerics.valid_depth_mask`). Equal to
    ``F.smooth_l1_loss(estimate[valid], target[valid])`` when some pixel is valid, without a host sync.
    No valid pixel gives 0 that still carries a graph to ``estimate`` (never NaN), and non-finite
    values at invalid pixels do not leak into the loss or its gradient.

    The difference and the mean are computed in float32 for float16/bfloat16 inputs (float64 for
    float64), so half-precision inputs give the float32 value at any size.

    Args:
        estimate: ``(B, H, W)`` predicted depth (floating point).
        target: ``(B, H, W)`` ground truth: floating point, or integer depths (e.g. a ``uint16`` map in
            millimetres), upcast to the accumulation dtype; bool and complex are refused.
        mask: ``(B, H, W)`` bool or real numbers (valid where > 0.5); complex is refused.
        beta: the smooth-L1 threshold, a finite number ``>= 0`` (0 gives L1), in the unit of the error.
        scale: ``(B, H, W)`` per-pixel unit of the error, or ``None`` (depth units): the loss is then the
            smooth-L1 of ``(estimate - target) / scale``, and a pixel whose ``scale`` is not finite and
            ``> 0`` is not valid.

    Returns:
        A scalar loss of dtype ``accumulation_dtype(estimate, target)``: the promoted dtype of the
        inputs, at least float32.

    Raises:
        ValueError: ``target``, ``mask`` or ``scale`` of another shape than ``estimate``, or a bad ``beta``.
        TypeError: ``estimate`` or ``scale`` not floating point, ``target`` not real numbers, ``mask`` not bool
            or real numbers.

    Example:
        >>> est = torch.zeros(1, 2, 2, requires_grad=True)
        >>> masked_smooth_l1(est, torch.ones(1, 2, 2), torch.zeros(1, 2, 2)).item()
        0.0
        >>> masked_smooth_l1(est.half(), torch.ones(1, 2, 2).half(), torch.ones(1, 2, 2)).dtype
        torch.float32
        >>> unit = torch.tensor([[[0.25, 1.0], [1.0, float("inf")]]])  # the last pixel is left out
        >>> ones = torch.ones(1, 2, 2)
        >>> masked_smooth_l1(est, ones, ones, beta=0.0, scale=unit).item()  # (4 + 1 + 1) / 3
        2.0
    """
    check_shape(estimate, "estimate", ["*"])
    check_floating(estimate, "estimate")
    check_real(target, "target")
    check_real(mask, "mask", allow_bool=True)
    beta = check_nonnegative(beta, "beta")
    shapes = {"target": target, "mask": mask} | ({} if scale is None else {"scale": scale})
    for name, tensor in shapes.items():
        if tensor.shape != estimate.shape:
            raise ValueError(
                f"`{name}` {tuple(tensor.shape)} must have the shape of `estimate` {tuple(estimate.shape)} (B, H, W)"
            )
    dtype = accumulation_dtype(estimate, target)
    valid = valid_depth_mask(target, mask)
    zero = torch.zeros((), dtype=dtype, device=target.device)
    if scale is not None:
        check_floating(scale, "scale")
        valid = valid & torch.isfinite(scale) & (scale > 0)
    safe_target = torch.where(valid, target.to(dtype), zero)
    diff = torch.where(valid, estimate.to(dtype) - safe_target, zero)
    if scale is not None:
        diff = diff / torch.where(valid, scale.to(dtype), torch.ones((), dtype=dtype, device=scale.device))
    per_pixel = F.smooth_l1_loss(diff, torch.zeros_like(diff), reduction="none", beta=beta)
    return per_pixel.sum() / valid.sum().clamp(min=1).to(dtype)
