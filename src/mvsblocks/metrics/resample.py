"""Ground truth on a prediction's pixel grid: nearest-neighbour resampling between two cameras of one pose.

A reconstruction made at a lower resolution (``mvsblocks reconstruct --max-size``: downscaled, then
centre-cropped to multiples of 32) has depth maps on its own pixel grid, described by the cams it
writes. The full-size ground truth is brought to that grid, not the other way round, so that every
predicted pixel is scored against one GT pixel and no depth is interpolated across an edge:

- both cameras share the pose (the same world→camera extrinsic) and differ only in ``K``, so the ray
  of prediction pixel ``(u, v)`` hits the GT image at ``K_gt K_pred⁻¹ (u, v, 1)``, and the depth
  (camera z) along it is the same;
- the GT pixel nearest to that position is read (positions are snapped to 1e-4 px first, and a tie goes
  to the higher index: the rule of :func:`mvsblocks.data.image_fit.fit_map`, so a reconstruction's
  resize and crop read exactly the GT pixels that the data pipeline gives a network at that size);
- a prediction pixel whose position falls outside the GT image gets ``fill`` (invalid).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["SNAP", "resample_to_camera"]

#: positions are rounded to this many pixels before the nearest pixel is taken (ties independent of
#: the rounding of the cams' numbers in text)
SNAP = 1e-4


def _intrinsic(K: Any, name: str) -> np.ndarray:
    matrix = np.asarray(K, dtype=np.float64)
    if matrix.shape != (3, 3) or not np.isfinite(matrix).all():
        raise ValueError(f"`{name}` must be a finite (3, 3) intrinsic matrix, got shape {matrix.shape}")
    if abs(np.linalg.det(matrix)) == 0:
        raise ValueError(f"`{name}` is singular")
    return matrix


def resample_to_camera(
    array: np.ndarray, source_K: Any, target_K: Any, target_hw: tuple[int, int], fill: Any = 0
) -> tuple[np.ndarray, np.ndarray]:
    """``array`` (seen by ``source_K``) on the pixel grid of ``target_K`` of the same pose, nearest pixel.

    Args:
        array: ``(H, W)`` map of the source camera (a GT depth map or mask).
        source_K: ``(3, 3)`` intrinsics of ``array``'s grid.
        target_K: ``(3, 3)`` intrinsics of the target grid (e.g. a downscaled, cropped reconstruction).
        target_hw: the target ``(h, w)``.
        fill: the value of target pixels whose ray leaves the source image.

    Returns:
        ``(h, w)`` resampled map (``array``'s dtype) and ``(h, w)`` bool: where the ray hits the source image.

    Example:
        >>> gt = np.arange(16.0).reshape(4, 4)
        >>> K = np.array([[4.0, 0, 1.5], [0, 4.0, 1.5], [0, 0, 1]])
        >>> half = np.array([[2.0, 0, 0.5], [0, 2.0, 0.5], [0, 0, 1]])  # the 2 x 2 downscale (half-pixel centres)
        >>> resample_to_camera(gt, K, half, (2, 2))[0].tolist()
        [[5.0, 7.0], [13.0, 15.0]]
    """
    array = np.asarray(array)
    if array.ndim != 2:
        raise ValueError(f"`array` must be 2-D (H, W), got shape {array.shape}")
    height, width = (int(n) for n in target_hw)
    if height < 1 or width < 1:
        raise ValueError(f"`target_hw` must be positive, got {target_hw!r}")
    mapping = _intrinsic(source_K, "source_K") @ np.linalg.inv(_intrinsic(target_K, "target_K"))
    v, u = np.meshgrid(np.arange(height, dtype=np.float64), np.arange(width, dtype=np.float64), indexing="ij")
    x, y, w = np.einsum("ij,jhw->ihw", mapping, np.stack([u, v, np.ones_like(u)]))
    columns = np.floor(np.round(x / w / SNAP) * SNAP + 0.5).astype(np.int64)
    rows = np.floor(np.round(y / w / SNAP) * SNAP + 0.5).astype(np.int64)
    inside = (columns >= 0) & (columns < array.shape[1]) & (rows >= 0) & (rows < array.shape[0])
    out = np.full((height, width), fill, dtype=array.dtype)
    out[inside] = array[rows[inside], columns[inside]]
    return out, inside
