"""Fitting a stored view to the network input: resize, centre-crop, and the matching ground-truth sampling.

Convention:
    A fit first resizes the image from ``in_hw`` to ``resized_hw`` (bilinear, half-pixel centred,
    antialiased; ``K`` gets the matching ``"resize"`` update), then crops ``out_hw`` at ``(top, left)``,
    which shifts the principal point. Ground-truth maps follow with nearest sampling: maps stored at a
    lower resolution than the image are first brought to the image grid in the **stride** convention
    (:func:`stride_sample`: output pixel ``i`` reads input ``i * in / out``), then resized with
    half-pixel-centred nearest sampling and cropped like the image.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple, Optional, Sequence, Tuple

import numpy as np
import torch
import torch.nn.functional as F

from mvsblocks.geometry import scale_intrinsics

__all__ = ["ImageFit", "fit_image", "fit_map", "plan_image_fit", "stride_sample"]


def _nearest_index(size_in: int, size_out: int, half_pixel: bool) -> np.ndarray:
    """Nearest input indices for stride (``i * r``) or half-pixel (``(i + 0.5) * r - 0.5``) centres."""
    ratio = size_in / size_out
    position = np.arange(size_out) * ratio if not half_pixel else (np.arange(size_out) + 0.5) * ratio - 0.5
    return np.clip(np.floor(position + 0.5).astype(np.int64), 0, size_in - 1)


def stride_sample(array: np.ndarray, out_hw: Tuple[int, int]) -> np.ndarray:
    """Nearest sampling in the stride convention: output pixel ``i`` reads input ``round(i * in / out)``.

    For an integer downsampling factor ``r`` this is ``array[::r, ::r]``; for upsampling it repeats
    the nearest input pixel.

    Args:
        array: ``(H, W, ...)``.
        out_hw: the output ``(h, w)``.

    Returns:
        ``(h, w, ...)``.

    Example:
        >>> stride_sample(np.arange(16).reshape(4, 4), (2, 2)).tolist()
        [[0, 2], [8, 10]]
    """
    rows = _nearest_index(array.shape[0], out_hw[0], half_pixel=False)
    cols = _nearest_index(array.shape[1], out_hw[1], half_pixel=False)
    return array[rows][:, cols]


class ImageFit(NamedTuple):
    """How an image of ``in_hw`` becomes the network input: resize to ``resized_hw``, then crop.

    Attributes:
        in_hw: the stored image ``(H, W)``.
        resized_hw: the size after resizing (``in_hw`` when nothing is resized).
        top, left: the crop's offset in the resized image.
        out_hw: the final ``(H, W)``.
    """

    in_hw: Tuple[int, int]
    resized_hw: Tuple[int, int]
    top: int
    left: int
    out_hw: Tuple[int, int]


def plan_image_fit(
    in_hw: Tuple[int, int],
    what: str,
    *,
    stage_scales: Sequence[float],
    size_multiple: int,
    max_hw: Optional[Tuple[int, int]] = None,
    resize_hw: Optional[Tuple[int, int]] = None,
    crop_to_multiple: bool = False,
) -> ImageFit:
    """Plan the resize and centre crop of an image of ``in_hw`` (see :class:`~mvsblocks.data.MVSDataset`).

    Args:
        in_hw: the stored image ``(H, W)``.
        what: names the image in error messages.
        stage_scales: every stage's scale must map the final size to whole pixels.
        size_multiple: the final ``H`` and ``W`` must be multiples of this.
        max_hw: downscale (one factor, aspect kept) images larger than this ``(H_max, W_max)``.
        resize_hw: resize every image to exactly this ``(H, W)``.
        crop_to_multiple: centre-crop each side down to a multiple of ``size_multiple``.

    Raises:
        ValueError: the final size is not a multiple of ``size_multiple`` or does not divide into a
            stage scale (the message suggests the arguments that fix it).

    Example:
        >>> plan_image_fit((70, 100), "img", stage_scales=(0.25, 1.0), size_multiple=32, crop_to_multiple=True)
        ImageFit(in_hw=(70, 100), resized_hw=(70, 100), top=3, left=2, out_hw=(64, 96))
    """
    height, width = in_hw
    resized = (height, width) if resize_hw is None else resize_hw
    if max_hw is not None and (height > max_hw[0] or width > max_hw[1]):
        factor = min(max_hw[0] / height, max_hw[1] / width)
        resized = (max(1, math.floor(height * factor + 0.5)), max(1, math.floor(width * factor + 0.5)))
    out = resized
    m = size_multiple
    if crop_to_multiple:
        out = (resized[0] // m * m, resized[1] // m * m)
        if min(out) == 0:
            raise ValueError(f"{what}: image {resized[0]}x{resized[1]} is smaller than size_multiple={m}")
    if out[0] % m or out[1] % m:
        raise ValueError(
            f"{what}: image size {out[0]}x{out[1]} (H x W) is not a multiple of {m}; pass "
            f"crop_to_multiple=True, resize_hw, a max_hw whose result is a multiple of {m}, "
            "or another size_multiple"
        )
    for scale in stage_scales:
        if not (float(out[0] * scale).is_integer() and float(out[1] * scale).is_integer()):
            raise ValueError(f"{what}: image size {out[0]}x{out[1]} does not divide into stage scale {scale}")
    top, left = (resized[0] - out[0]) // 2, (resized[1] - out[1]) // 2
    return ImageFit((height, width), resized, top, left, out)


def fit_image(image: torch.Tensor, intrinsic: torch.Tensor, fit: ImageFit) -> Tuple[torch.Tensor, torch.Tensor]:
    """Apply ``fit`` to an image ``(C, H, W)`` in ``[0, 1]`` and its ``K (3, 3)``.

    Returns:
        The fitted image ``(C, h, w)`` (contiguous, still in ``[0, 1]``) and its float32 ``K (3, 3)``.
    """
    K = intrinsic
    if fit.resized_hw != fit.in_hw:
        image = F.interpolate(image[None], size=fit.resized_hw, mode="bilinear", align_corners=False, antialias=True)[0]
        image = image.clamp_(0.0, 1.0)
        scale = (fit.resized_hw[1] / fit.in_hw[1], fit.resized_hw[0] / fit.in_hw[0])
        K = scale_intrinsics(K, scale, mode="resize")
    image = image[:, fit.top : fit.top + fit.out_hw[0], fit.left : fit.left + fit.out_hw[1]]
    K = K.clone()
    K[0, 2] -= fit.left
    K[1, 2] -= fit.top
    return image.contiguous(), K.float()


def fit_map(array: np.ndarray, fit: ImageFit, path: Path) -> np.ndarray:
    """Bring a ground-truth map ``(h, w)`` to the image grid, then apply the image's resize and crop.

    Args:
        array: a depth or mask map whose size is the image's divided by one factor for both axes.
        fit: the image's fit.
        path: names the map in error messages.

    Returns:
        ``fit.out_hw`` (nearest samples of ``array``; the dtype is kept).

    Raises:
        ValueError: ``array`` and the image differ by unequal factors along ``H`` and ``W``.
    """
    if array.shape != fit.in_hw:
        ratio_h, ratio_w = fit.in_hw[0] / array.shape[0], fit.in_hw[1] / array.shape[1]
        if abs(ratio_h - ratio_w) > 1e-9:
            raise ValueError(
                f"{path}: ground truth {array.shape} and image {fit.in_hw} differ by unequal factors "
                f"({ratio_h:g} vs {ratio_w:g})"
            )
        array = stride_sample(array, fit.in_hw)
    if fit.resized_hw != fit.in_hw:
        rows = _nearest_index(fit.in_hw[0], fit.resized_hw[0], half_pixel=True)
        cols = _nearest_index(fit.in_hw[1], fit.resized_hw[1], half_pixel=True)
        array = array[rows][:, cols]
    return array[fit.top : fit.top + fit.out_hw[0], fit.left : fit.left + fit.out_hw[1]]
