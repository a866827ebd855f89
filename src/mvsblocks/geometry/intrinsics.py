"""Pinhole intrinsics: padding ``K`` to 4×4 and scaling it for a resampled image.

Convention:
    ``K (..., 3, 3)`` is valid at the resolution of the tensor it is applied to; pixel centres sit at
    integer coordinates (pixel ``(u, v)`` covers ``[u - 0.5, u + 0.5]``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Union

import torch

from mvsblocks.validation import RangeError, check_choice, check_shape

__all__ = ["Scale", "pad_intrinsics", "scale_intrinsics"]

#: a resampling factor: one for both axes, or ``(sx, sy)``
Scale = Union[float, Sequence[float]]


def pad_intrinsics(intrinsics: torch.Tensor) -> torch.Tensor:
    """Pad ``K (..., 3, 3)`` to ``(..., 4, 4)`` with a unit bottom-right entry."""
    check_shape(intrinsics, "intrinsics", ["*", "3", "3"])
    padded = torch.zeros(*intrinsics.shape[:-2], 4, 4, dtype=intrinsics.dtype, device=intrinsics.device)
    padded[..., :3, :3] = intrinsics
    padded[..., 3, 3] = 1.0
    return padded


def scale_intrinsics(intrinsics: torch.Tensor, scale: Scale, mode: str = "stride") -> torch.Tensor:
    """Intrinsics for an image resampled by ``scale`` (``(sx, sy)`` or one factor for both).

    Args:
        intrinsics: ``K (..., 3, 3)``.
        scale: new size / old size, e.g. ``0.25`` for the 1/4 pyramid level.
        mode: ``"stride"`` multiplies the first two rows by the scale (``c' = s c``). That is exact for
            features made by strided convolutions, whose pixel ``i`` sits on input pixel ``i / s``, and it
            is the DTU/CasMVSNet convention. ``"resize"`` is exact for an image resized with
            half-pixel-centred interpolation (``align_corners=False``): ``c' = s (c + 0.5) - 0.5``.

    Returns:
        The scaled ``K (..., 3, 3)``.
    """
    check_shape(intrinsics, "intrinsics", ["*", "3", "3"])
    check_choice(mode, "mode", ("stride", "resize"))
    sx, sy = (float(scale), float(scale)) if isinstance(scale, (int, float)) else map(float, scale)
    if not (0 < sx < float("inf") and 0 < sy < float("inf")):
        raise RangeError(f"`scale` must be positive, got {scale!r}", argument="scale", expected="> 0", got=scale)
    scaled = intrinsics.clone()
    scaled[..., 0, :] = intrinsics[..., 0, :] * sx
    scaled[..., 1, :] = intrinsics[..., 1, :] * sy
    if mode == "resize":
        scaled[..., 0, 2] += 0.5 * (sx - 1.0)
        scaled[..., 1, 2] += 0.5 * (sy - 1.0)
    return scaled
