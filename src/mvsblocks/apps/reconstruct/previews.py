"""Colour-mapped PNG previews of depth maps (numpy only: no plotting library needed)."""

from __future__ import annotations

from typing import Any, Optional, Tuple

import numpy as np

__all__ = ["PALETTE", "colorize_depth"]

#: Control colours (RGB in [0, 1]) of the near-to-far colour map, close to matplotlib's "viridis".
PALETTE = np.array(
    [
        [0.267, 0.005, 0.329],
        [0.229, 0.322, 0.546],
        [0.128, 0.567, 0.551],
        [0.369, 0.789, 0.383],
        [0.993, 0.906, 0.144],
    ]
)


def colorize_depth(depth: Any, value_range: Optional[Tuple[float, float]] = None) -> np.ndarray:
    """Map a depth map to colours: near is dark violet, far is yellow, no depth is black.

    Args:
        depth: ``(H, W)``; ``0`` or non-finite values mean no depth.
        value_range: ``(near, far)`` mapped to the ends of :data:`PALETTE`; default the 2nd and 98th
            percentiles of the valid depths.

    Returns:
        ``(H, W, 3)`` uint8.

    Example:
        >>> rgb = colorize_depth(np.array([[1.0, 2.0], [3.0, 0.0]]), (1.0, 3.0))
        >>> rgb[0, 0].tolist(), rgb[1, 0].tolist(), rgb[1, 1].tolist()
        ([68, 1, 84], [253, 231, 37], [0, 0, 0])
    """
    if hasattr(depth, "detach"):
        depth = depth.detach().cpu().numpy()
    data = np.asarray(depth, dtype=np.float64)
    if data.ndim != 2:
        raise ValueError(f"`depth` must have shape (H, W), got {data.shape}")
    valid = np.isfinite(data) & (data > 0)
    rgb = np.zeros((*data.shape, 3), dtype=np.uint8)
    if not valid.any():
        return rgb
    near, far = value_range if value_range is not None else np.percentile(data[valid], (2.0, 98.0))
    scale = max(far - near, 1e-12)
    t = np.clip((data[valid] - near) / scale, 0.0, 1.0) * (len(PALETTE) - 1)
    low = np.minimum(np.floor(t).astype(np.int64), len(PALETTE) - 2)
    weight = (t - low)[:, None]
    colours = PALETTE[low] * (1.0 - weight) + PALETTE[low + 1] * weight
    rgb[valid] = np.round(colours * 255.0).astype(np.uint8)
    return rgb
