"""Window matching between a reference image and a source image on the same pixel grid: ZNCC and census.

Convention:
    - ``reference`` and ``source`` are ``(B, C, H, W)`` on the reference pixel grid (e.g. a source view
      warped by a plane-induced homography). ``mask (B, H, W)`` bool is True where the source sample is
      valid (inside the source image, in front of its camera); ``None`` means everywhere.
    - A window of odd side ``window`` is centred on each pixel. Its statistics use only the pixels that
      are inside the image and valid in ``mask``: warped samples outside a source image never count.
    - **ZNCC** (zero-mean normalised cross-correlation) of a window is
      ``cov(r, s) / sqrt(var(r) var(s))`` in ``[-1, 1]``, from box-filtered means (population moments),
      per channel, then averaged over ``C`` (pass grey images for a grey-level score). It is invariant to
      a gain ``> 0`` and an offset of either image. A window where ``r`` or ``s`` is flat (texture-less)
      scores 0, neither a match nor an anti-match: flat means a variance ``<=`` :data:`FLAT_VARIANCE`
      times the window's mean square, after subtracting each image's mean (a standard deviation below
      1 % of the window's RMS level).
    - **Census** (Zabih and Woodfill, 1994) of a grey pixel is the bit string ``neighbour < centre`` over
      the ``window² - 1`` neighbours, where "less" means by more than :data:`CENSUS_TIE` times the image's
      RMS intensity (so the rounding of a warp never flips the bit of two equal intensities). The
      distance of two windows is the fraction of differing bits among the bits valid in both (the
      neighbour inside the image and valid in ``mask``), in ``[0, 1]``; 0 where no bit is valid. Colour
      images are averaged to grey first. Invariant, up to near-ties, to any increasing intensity map,
      so to a gain and an offset.
"""

from __future__ import annotations

from typing import Optional

import torch
import torch.nn.functional as F

from mvsblocks.baselines.filters import box_filter
from mvsblocks.validation import check_finite, check_floating, check_positive_int, check_shape

__all__ = [
    "CENSUS_TIE",
    "FLAT_VARIANCE",
    "census_distance",
    "census_hamming",
    "census_tolerance",
    "census_transform",
    "check_window",
    "window_zncc",
    "zncc",
]

#: A window is flat (texture-less) when its variance is at most this fraction of its mean square.
FLAT_VARIANCE = 1e-4
#: A census neighbour is darker than the centre when it is below it by more than this times the RMS intensity.
CENSUS_TIE = 1e-5


def check_window(window: int, name: str = "window", minimum: int = 3) -> None:
    """Raise ``ValueError`` unless ``window`` is an odd integer ``>= minimum``."""
    check_positive_int(window, name, minimum)
    if window % 2 == 0:
        raise ValueError(f"`{name}` must be odd, got {window}")


def _validate_pair(reference: torch.Tensor, source: torch.Tensor, mask: Optional[torch.Tensor], window: int) -> None:
    check_shape(reference, "reference", ["B", "C", "H", "W"])
    check_shape(source, "source", ["B", "C", "H", "W"])
    check_floating(reference, "reference")
    check_floating(source, "source")
    if source.shape != reference.shape:
        raise ValueError(f"`source` (B, C, H, W)={tuple(source.shape)} must match `reference` {tuple(reference.shape)}")
    if mask is not None:
        check_shape(mask, "mask", ["B", "H", "W"])
        if mask.dtype != torch.bool or mask.shape != reference.shape[:1] + reference.shape[2:]:
            raise ValueError(
                f"`mask` must be a bool (B, H, W)={(reference.shape[0], *reference.shape[2:])} tensor, "
                f"got {mask.dtype} {tuple(mask.shape)}"
            )
    check_window(window)
    check_finite(reference, "reference")
    check_finite(source, "source")


def window_zncc(reference: torch.Tensor, source: torch.Tensor, weights: torch.Tensor, radius: int) -> torch.Tensor:
    """The windowed ZNCC of :func:`zncc` from inputs already centred by their image means (no checks).

    Args:
        reference: ``(..., C, H, W)``, broadcastable to ``source``.
        source: ``(..., C, H, W)``.
        weights: ``(..., 1, H, W)`` 0/1 float, the valid source samples.
        radius: ``window // 2``.

    Returns:
        ``(..., H, W)``, the score averaged over ``C`` (0 in flat windows and where no sample is valid).
    """
    ref_w, src_w = weights * reference, weights * source
    ref_w, src_w = torch.broadcast_tensors(ref_w, src_w)
    stack = torch.cat([weights.expand_as(src_w[..., :1, :, :]), ref_w, src_w, ref_w * reference,
                       src_w * source, ref_w * source], dim=-3)  # fmt: skip
    means = box_filter(stack, radius)
    C = source.shape[-3]
    count, mean_r, mean_s, mean_rr, mean_ss, mean_rs = means.split([1, C, C, C, C, C], dim=-3)
    count = count.clamp_min(torch.finfo(means.dtype).tiny)
    mean_r, mean_s = mean_r / count, mean_s / count
    square_r, square_s = mean_rr / count, mean_ss / count
    var_r = (square_r - mean_r * mean_r).clamp_min(0.0)
    var_s = (square_s - mean_s * mean_s).clamp_min(0.0)
    cov = mean_rs / count - mean_r * mean_s
    flat = (var_r <= FLAT_VARIANCE * square_r) | (var_s <= FLAT_VARIANCE * square_s)
    denominator = torch.where(flat, torch.ones_like(var_r), (var_r * var_s).sqrt())
    score = torch.where(flat, torch.zeros_like(cov), cov / denominator).clamp(-1.0, 1.0)
    return score.mean(dim=-3)


def _centred(image: torch.Tensor) -> torch.Tensor:
    dtype = torch.promote_types(image.dtype, torch.float32)
    image = image.to(dtype)
    return image - image.mean(dim=(-2, -1), keepdim=True)


def zncc(
    reference: torch.Tensor, source: torch.Tensor, window: int = 5, mask: Optional[torch.Tensor] = None
) -> torch.Tensor:
    """Zero-mean normalised cross-correlation of every window of ``reference`` and ``source``.

    Args:
        reference: ``(B, C, H, W)``.
        source: ``(B, C, H, W)`` on the reference grid.
        window: odd side ``>= 3`` of the square window.
        mask: ``(B, H, W)`` bool, the valid source samples (``None``: all).

    Returns:
        ``(B, H, W)`` in ``[-1, 1]``, averaged over ``C``; 0 in flat windows (see the module docstring).
        Where ``mask`` is False the value only reflects the valid neighbours: callers leave those
        pixels out.

    Example:
        >>> ref = torch.rand(1, 1, 16, 16)
        >>> score = zncc(ref, 3.0 * ref + 1.0, window=5)  # a gain and an offset
        >>> bool(score.min() > 0.9999)
        True
        >>> zncc(ref, torch.full_like(ref, 0.5)).abs().max().item()  # texture-less: neutral
        0.0
    """
    _validate_pair(reference, source, mask, window)
    weights = torch.ones_like(reference[:, :1]) if mask is None else mask[:, None].to(reference.dtype)
    ref, src = _centred(reference), _centred(source)
    return window_zncc(ref, src, weights.to(ref.dtype), window // 2)


def _offsets(window: int):
    radius = window // 2
    return [(dy, dx) for dy in range(-radius, radius + 1) for dx in range(-radius, radius + 1) if dy or dx]


def _shifted(padded: torch.Tensor, dy: int, dx: int, radius: int, height: int, width: int) -> torch.Tensor:
    return padded[..., radius + dy : radius + dy + height, radius + dx : radius + dx + width]


def census_transform(image: torch.Tensor, window: int = 5) -> torch.Tensor:
    """The census bits of every pixel: ``neighbour < centre`` on the grey image.

    Args:
        image: ``(B, C, H, W)`` (averaged to grey over ``C``).
        window: odd side ``>= 3``.

    Returns:
        ``(B, window² - 1, H, W)`` bool, neighbours in row-major order without the centre; False for
        neighbours outside the image.

    Example:
        >>> census_transform(torch.tensor([[[[0.0, 1, 2], [3, 4, 5], [6, 7, 8]]]]), 3)[0, :, 1, 1].tolist()
        [True, True, True, True, False, False, False, False]
    """
    check_shape(image, "image", ["B", "C", "H", "W"])
    check_floating(image, "image")
    check_window(window)
    grey = image.mean(dim=1, keepdim=True)
    radius, (height, width) = window // 2, grey.shape[-2:]
    padded = F.pad(grey, (radius, radius, radius, radius), value=float("inf"))  # inf < x is never True
    threshold = grey - census_tolerance(grey)
    bits = [_shifted(padded, dy, dx, radius, height, width) < threshold for dy, dx in _offsets(window)]
    return torch.cat(bits, dim=1)


def census_tolerance(grey: torch.Tensor) -> torch.Tensor:
    """:data:`CENSUS_TIE` times the RMS of each grey image ``(B, 1, H, W)``: ``(B, 1, 1, 1)``."""
    return CENSUS_TIE * grey.square().mean(dim=(-2, -1), keepdim=True).sqrt()


def census_hamming(
    reference: torch.Tensor,
    source: torch.Tensor,
    valid: torch.Tensor,
    window: int,
    tolerances: tuple[torch.Tensor, torch.Tensor],
) -> torch.Tensor:
    """The normalised census distance of :func:`census_distance` on grey inputs (no checks).

    Args:
        reference: ``(B, 1, H, W)`` grey, broadcast against ``source`` (e.g. over depth slices).
        source: ``(B, X, H, W)`` grey (``X`` any, e.g. depth slices of warped source images).
        valid: ``(B, X, H, W)`` bool, the valid source samples.
        window: odd side.
        tolerances: the :func:`census_tolerance` of the reference and of the source image.

    Returns:
        ``(B, X, H, W)`` in ``[0, 1]``.
    """
    radius, (height, width) = window // 2, source.shape[-2:]
    pad = (radius, radius, radius, radius)
    ref_padded, src_padded = F.pad(reference, pad), F.pad(source, pad)
    valid_padded = F.pad(valid.to(torch.uint8), pad).bool()  # outside the image: never valid
    differ = torch.zeros(source.shape, dtype=source.dtype, device=source.device)
    ref_threshold, src_threshold = reference - tolerances[0], source - tolerances[1]
    for dy, dx in _offsets(window):
        ref_bit = _shifted(ref_padded, dy, dx, radius, height, width) < ref_threshold
        src_bit = _shifted(src_padded, dy, dx, radius, height, width) < src_threshold
        differ += (src_bit != ref_bit) & _shifted(valid_padded, dy, dx, radius, height, width)
    area = float(window * window)
    counts = F.avg_pool2d(valid.to(source.dtype).reshape(-1, height, width), window, 1, radius,
                          count_include_pad=True).reshape(source.shape)  # fmt: skip
    total = (counts * area).round() - valid.to(source.dtype)  # valid neighbours, the centre left out
    return torch.where(total > 0, differ / total.clamp_min(1.0), torch.zeros_like(differ))


def census_distance(
    reference: torch.Tensor, source: torch.Tensor, window: int = 5, mask: Optional[torch.Tensor] = None
) -> torch.Tensor:
    """Normalised Hamming distance of the census bit strings of ``reference`` and ``source``.

    Args:
        reference: ``(B, C, H, W)`` (averaged to grey over ``C``).
        source: ``(B, C, H, W)`` on the reference grid.
        window: odd side ``>= 3``.
        mask: ``(B, H, W)`` bool, the valid source samples (``None``: all).

    Returns:
        ``(B, H, W)`` in ``[0, 1]``: the fraction of differing bits among those valid in both images.

    Example:
        >>> ref = torch.rand(1, 3, 16, 16)
        >>> census_distance(ref, 0.5 * ref + 0.2).max().item()  # order-preserving: identical bits
        0.0
        >>> bool(census_distance(ref, torch.rand(1, 3, 16, 16)).mean() > 0.3)
        True
    """
    _validate_pair(reference, source, mask, window)
    dtype = torch.promote_types(reference.dtype, torch.float32)
    ref = reference.to(dtype).mean(dim=1, keepdim=True)
    src = source.to(dtype).mean(dim=1, keepdim=True)
    valid = torch.ones_like(src, dtype=torch.bool) if mask is None else mask[:, None]
    return census_hamming(ref, src, valid, window, (census_tolerance(ref), census_tolerance(src)))[:, 0]
