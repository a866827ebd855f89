"""Edge-aware and plain local means for cost aggregation: a box filter and He et al.'s guided filter.

Convention:
    - A filter of radius ``r`` averages the ``(2r + 1) × (2r + 1)`` window centred on each pixel. At the
      image borders the window is cut to the pixels inside the image and the mean is taken over those
      (``avg_pool2d(count_include_pad=False)``), so a constant image stays constant everywhere.
    - The box filter is separable: one pass along ``W``, one along ``H`` (``O(r)`` per pixel).
    - The guided filter (He, Sun and Tang, "Guided Image Filtering", ECCV 2010 / TPAMI 2013) fits, in
      every window ``ω_k``, the linear model ``q = a_k I + b_k`` of the input ``p`` on the guide ``I``:
      ``a_k = cov_k(I, p) / (var_k(I) + eps)``, ``b_k = mean_k(p) - a_k mean_k(I)``, then averages the
      models of every window that covers a pixel: ``q_i = mean_{k ∋ i}(a_k) I_i + mean_{k ∋ i}(b_k)``.
      ``eps`` is in squared guide units (``1e-4`` is a 1 % intensity step for a guide in ``[0, 1]``).
      As ``eps → ∞``, ``a → 0`` and ``q`` tends to the box mean of the box mean of ``p``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from mvsblocks.validation import check_dim_size, check_finite, check_floating, check_positive_int, check_shape

__all__ = [
    "GuidedFilter",
    "box_filter",
    "guided_filter",
    "guided_filter_unchecked",
    "masked_box_filter",
    "validate_radius_eps",
]


def validate_radius_eps(radius: int, eps: float, prefix: str = "") -> None:
    """Raise ``ValueError`` unless ``radius`` is an integer >= 0 and ``eps`` a finite number > 0.

    ``prefix`` is prepended to the names in the messages (e.g. ``"sweep_"`` for a settings field).
    """
    check_positive_int(radius, f"{prefix}radius", minimum=0)
    if isinstance(eps, bool) or not isinstance(eps, (int, float)) or not (0 < eps < float("inf")):
        raise ValueError(f"`{prefix}eps` must be a finite number > 0, got {eps!r}")


def box_filter(x: torch.Tensor, radius: int) -> torch.Tensor:
    """Mean of every ``(2·radius + 1)²`` window, over the pixels inside the image (no input checks).

    Args:
        x: ``(..., H, W)`` floating point; every leading slice is filtered on its own.
        radius: ``r >= 0`` (0 returns ``x``).

    Returns:
        ``(..., H, W)``, the window means.

    Example:
        >>> x = torch.zeros(1, 1, 5, 5); x[..., 2, 2] = 9.0
        >>> box_filter(x, 1)[0, 0, 1:4, 1:4]
        tensor([[1., 1., 1.],
                [1., 1., 1.],
                [1., 1., 1.]])
        >>> box_filter(torch.full((2, 4, 6), 3.0), 2).unique()  # borders average fewer pixels
        tensor([3.])
    """
    if radius == 0:
        return x
    height, width = x.shape[-2:]
    flat = x.reshape(-1, height, width)  # avg_pool2d takes an unbatched (C, H, W)
    size = 2 * radius + 1
    flat = F.avg_pool2d(flat, (1, size), stride=1, padding=(0, radius), count_include_pad=False)
    flat = F.avg_pool2d(flat, (size, 1), stride=1, padding=(radius, 0), count_include_pad=False)
    return flat.reshape(x.shape)


def masked_box_filter(x: torch.Tensor, weights: torch.Tensor, radius: int) -> torch.Tensor:
    """The window mean of ``x`` over the pixels where ``weights`` is 1 (normalised convolution; no checks).

    Args:
        x: ``(..., H, W)``.
        weights: 0/1 floats broadcastable to ``x``.
        radius: ``r >= 0``.

    Returns:
        ``(..., H, W)``: ``box(w x) / box(w)``, 0 where no pixel of the window has weight 1.

    Example:
        >>> x = torch.tensor([[[1.0, 5.0, 3.0]]]); w = torch.tensor([[[1.0, 0.0, 1.0]]])
        >>> masked_box_filter(x, w, 1)  # the 5 is left out of every window
        tensor([[[1., 2., 3.]]])
    """
    weights = weights.expand_as(x)
    total, count = box_filter(torch.stack([weights * x, weights]), radius).unbind(0)
    return torch.where(count > 0, total / count.clamp_min(torch.finfo(count.dtype).tiny), torch.zeros_like(total))


def _validate_guided(guide: torch.Tensor, src: torch.Tensor, radius: int, eps: float) -> None:
    check_shape(guide, "guide", ["B", "1", "H", "W"])
    check_shape(src, "src", ["B", "C", "H", "W"])
    check_floating(guide, "guide")
    check_floating(src, "src")
    check_dim_size(src, "src", 0, guide.shape[0], "B", "guide")
    check_dim_size(src, "src", 2, guide.shape[2], "H", "guide")
    check_dim_size(src, "src", 3, guide.shape[3], "W", "guide")
    validate_radius_eps(radius, eps)
    check_finite(guide, "guide")
    check_finite(src, "src")


def guided_filter_unchecked(guide: torch.Tensor, src: torch.Tensor, radius: int, eps: float) -> torch.Tensor:
    """:func:`guided_filter` without input checks (for loops that validated once)."""
    dtype = torch.promote_types(torch.promote_types(guide.dtype, src.dtype), torch.float32)
    guide, src = guide.to(dtype), src.to(dtype)
    centre = guide.mean(dim=(-2, -1), keepdim=True)  # any constant: it conditions E[I²] - E[I]²
    guide = guide - centre
    mean_i = box_filter(guide, radius)
    var_i = (box_filter(guide * guide, radius) - mean_i * mean_i).clamp_min(0.0)
    mean_p = box_filter(src, radius)
    cov_ip = box_filter(guide * src, radius) - mean_i * mean_p
    a = cov_ip / (var_i + eps)
    b = mean_p - a * mean_i
    return box_filter(a, radius) * guide + box_filter(b, radius)


def guided_filter(guide: torch.Tensor, src: torch.Tensor, radius: int, eps: float) -> torch.Tensor:
    """He et al.'s guided filter of every channel of ``src`` with the grey-level ``guide``.

    Args:
        guide: ``(B, 1, H, W)`` the guide image ``I`` (e.g. the grey reference image).
        src: ``(B, C, H, W)`` the input ``p``; each channel (e.g. each depth slice of a cost volume,
            ``C = D``) is filtered on its own with the same guide.
        radius: ``r >= 0``, windows of ``(2r + 1)²`` pixels.
        eps: ``> 0``, the regularisation of ``a``, in squared guide units.

    Returns:
        ``(B, C, H, W)``, in ``src``'s dtype promoted to at least float32.

    Convention:
        See the module docstring: windows are cut at the image borders, ``q = mean(a) I + mean(b)``.

    Example:
        >>> guide = torch.zeros(1, 1, 8, 8); guide[..., 4:] = 1.0  # an edge between columns 3 and 4
        >>> noisy = guide + 0.05 * torch.randn(1, 1, 8, 8)
        >>> out = guided_filter(guide, noisy, radius=2, eps=1e-3)
        >>> bool((out - guide).abs().max() < (noisy - guide).abs().max())  # smoothed, edge kept
        True
    """
    _validate_guided(guide, src, radius, eps)
    return guided_filter_unchecked(guide, src, radius, eps)


class GuidedFilter(nn.Module):
    """Module form of :func:`guided_filter`; holds ``radius`` and ``eps``.

    Args:
        radius: ``r >= 0``.
        eps: ``> 0``, in squared guide units.

    Shape:
        - guide: ``(B, 1, H, W)``, src: ``(B, C, H, W)``
        - output: ``(B, C, H, W)``

    Example:
        >>> f = GuidedFilter(radius=3, eps=1e-2)
        >>> f(torch.rand(2, 1, 16, 16), torch.full((2, 5, 16, 16), 0.7)).sub(0.7).abs().max().item() < 1e-5
        True
    """

    def __init__(self, radius: int = 4, eps: float = 1e-4) -> None:
        super().__init__()
        validate_radius_eps(radius, eps)
        self.radius = radius
        self.eps = eps

    def forward(self, guide: torch.Tensor, src: torch.Tensor) -> torch.Tensor:
        return guided_filter(guide, src, self.radius, self.eps)

    def extra_repr(self) -> str:
        return f"radius={self.radius}, eps={self.eps}"
