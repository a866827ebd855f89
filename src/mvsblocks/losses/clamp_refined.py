"""DDR-Net's clamp-refined depth and loss (paper Eqs. 5-7, and the refined term of Eq. 8).

Stage ``k``'s probability volume is cut to the next stage's range ``[lo, hi]`` (at stage ``k``'s
resolution), renormalised and soft-argmined. When ``[lo, hi]`` misses the ground truth the refined
depth deviates from it, which teaches REM to predict ranges that cover the truth.

Convention:
    ``probability (B, D, H, W)``, hypotheses ``(B, D)`` or ``(B, D, H, W)``, ``lo``/``hi``/depth
    ``(B, H, W)``.
"""

from __future__ import annotations

from typing import Optional

import torch
from torch import nn

from mvsblocks.losses.masked import masked_smooth_l1
from mvsblocks.losses.numerics import accumulation_dtype, check_nonnegative
from mvsblocks.validation import check_dim_size, check_floating, check_same_shape, check_shape

__all__ = ["ClampRefinedDepthLoss", "clamp_refined_depth"]


def _validate(probability: torch.Tensor, hypotheses: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor) -> None:
    """Shapes that agree with ``probability (B, D, H, W)``, and real floating-point dtypes (no bool, int, complex)."""
    check_shape(probability, "probability", ["B", "D", "H", "W"])
    check_shape(hypotheses, "hypotheses", ["B", "D"], ["B", "D", "H", "W"])
    check_floating(probability, "probability")
    check_floating(hypotheses, "hypotheses")
    if hypotheses.dim() == 4:
        check_same_shape(hypotheses, "hypotheses", probability, "probability", ("B", "D", "H", "W"))
    else:
        check_dim_size(hypotheses, "hypotheses", 0, probability.shape[0], "B", "probability")
        check_dim_size(hypotheses, "hypotheses", 1, probability.shape[1], "D", "probability")
    expected = (probability.shape[0], *probability.shape[2:])
    for name, bound in (("lo", lo), ("hi", hi)):
        check_shape(bound, name, ["B", "H", "W"])
        check_floating(bound, name)
        if tuple(bound.shape) != expected:
            raise ValueError(
                f"`{name}` must have shape (B, H, W)={expected} like `probability`, got {tuple(bound.shape)}"
            )


def _normalised(kept: torch.Tensor) -> torch.Tensor:
    """``kept / Σ_D kept``; a pixel whose kept mass is 0 gets uniform weights (the ``eps → 0`` limit)."""
    total = kept.sum(dim=1, keepdim=True)
    empty = total <= 0
    weights = kept / torch.where(empty, torch.ones_like(total), total)
    return torch.where(empty, torch.full_like(kept, 1.0 / kept.shape[1]), weights)


def _official_clamp(hypotheses: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor) -> torch.Tensor:
    """The official two-step clamp ``((L - hi).clamp(max=0) + hi - lo).clamp(min=0) + lo``.

    Its rounding decides which hypotheses count as "inside" (exactly like the official code), so it
    is kept verbatim as arithmetic for checkpoint- and loss-level compatibility.
    """
    upper = (hypotheses - hi).clamp(max=0) + hi
    return (upper - lo).clamp(min=0) + lo


def _soft_window(
    hypotheses: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor, temperature: float, inside: torch.Tensor
) -> torch.Tensor:
    """Sigmoid window ``σ((L - lo) / τ) σ((hi - L) / τ)``, ``τ = temperature ×`` the local hypothesis spacing.

    Where the spacing is 0 (one hypothesis, or all equal) the window has no width: it is the hard
    ``inside`` mask, instead of an edge ``1 / tiny`` steep whose gradient would explode.
    """
    spacing = ((hypotheses[:, -1] - hypotheses[:, 0]).abs() / max(hypotheses.shape[1] - 1, 1)).unsqueeze(1)
    spread = spacing > 0
    tau = temperature * torch.where(spread, spacing, torch.ones_like(spacing))
    soft = torch.sigmoid((hypotheses - lo) / tau) * torch.sigmoid((hi - hypotheses) / tau)
    return torch.where(spread, soft, inside.to(soft.dtype))


def clamp_refined_depth(
    probability: torch.Tensor,
    hypotheses: torch.Tensor,
    lo: torch.Tensor,
    hi: torch.Tensor,
    eps: float = 1e-10,
    soft_temperature: Optional[float] = None,
    detach_probability: bool = True,
) -> torch.Tensor:
    """The clamp-refined depth of paper Eqs. 5-7.

    Hypotheses are clamped to ``[lo, hi]``; the probability of every hypothesis the clamp moved is set to
    0; ``eps`` is added, the volume renormalised and soft-argmined with the clamped hypotheses.

    With ``soft_temperature`` the hard in/out mask becomes a sigmoid window whose edges are
    ``soft_temperature`` hypothesis spacings wide, so ``lo`` and ``hi`` (and through them REM) receive a
    real gradient; the hard clamp passes only about ``eps``-sized gradient to them.

    Args:
        probability: ``(B, D, H, W)`` stage-``k`` probability volume.
        hypotheses: ``(B, D)`` or ``(B, D, H, W)`` stage-``k`` hypotheses.
        lo: ``(B, H, W)`` next-range lower bound at stage ``k``'s resolution.
        hi: ``(B, H, W)`` next-range upper bound.
        eps: added to every probability before renormalising (official: 1e-10), so a range that cuts
            off all the mass still gives a finite depth (the mean of the clamped hypotheses). A finite
            number ``>= 0``; with 0, a pixel whose whole mass is cut off gets that same mean, never NaN.
        soft_temperature: ``None`` for the official hard clamp, else the window's edge width (``> 0``).
        detach_probability: detach ``probability`` and ``hypotheses`` (the official behaviour), so the
            loss trains only the range.

    Returns:
        Refined depth ``(B, H, W)`` of dtype ``accumulation_dtype(probability, hypotheses, lo, hi)`` (at
        least float32): the clamp, the renormalisation and the expectation run in that dtype, so
        float16/bfloat16 volumes give the float32 result (and ``eps`` does not underflow).

    Raises:
        ValueError: bad shapes (``hypotheses``, ``lo`` and ``hi`` must agree with ``probability``), or a
            negative/non-finite ``eps`` or ``soft_temperature``.
        TypeError: a tensor that is not real floating point (bool, integer or complex hypotheses or bounds).

    Convention:
        A degenerate range ``lo == hi`` gives ``lo``. So does an inverted one, ``lo > hi``, as in the
        official clamp (every hypothesis is clamped to ``lo``): it can occur legitimately, e.g. with the
        official ``first_item_only`` bounds on a batch whose items have different depth ranges, so it is
        not an error (and checking it would cost a device sync per stage).

    Example:
        >>> p = torch.softmax(torch.randn(1, 8, 2, 2), dim=1)
        >>> L = torch.linspace(1, 8, 8).view(1, 8, 1, 1).expand(1, 8, 2, 2)
        >>> covering = clamp_refined_depth(p, L, torch.zeros(1, 2, 2), torch.full((1, 2, 2), 9.0))
        >>> torch.allclose(covering, (p * L).sum(1))
        True
    """
    _validate(probability, hypotheses, lo, hi)
    eps = check_nonnegative(eps, "eps")
    soft_temperature = check_nonnegative(soft_temperature, "soft_temperature", positive=True, optional=True)
    dtype = accumulation_dtype(probability, hypotheses, lo, hi)
    if hypotheses.dim() == 2:
        hypotheses = hypotheses[..., None, None].expand_as(probability)
    if detach_probability:
        probability, hypotheses = probability.detach(), hypotheses.detach()
    probability, hypotheses = probability.to(dtype), hypotheses.to(dtype)
    lo, hi = lo.to(dtype).unsqueeze(1), hi.to(dtype).unsqueeze(1)
    clamped = _official_clamp(hypotheses, lo, hi)
    inside = hypotheses == clamped
    if soft_temperature is None:
        kept = torch.where(inside, probability, torch.zeros_like(probability))
    else:
        kept = probability * _soft_window(hypotheses, lo, hi, soft_temperature, inside)
    return torch.sum(_normalised(kept + eps) * clamped, dim=1)


class ClampRefinedDepthLoss(nn.Module):
    """Smooth-L1 between the clamp-refined depth and the ground truth over a mask (Eq. 8's refined term).

    Args:
        eps: see :func:`clamp_refined_depth`.
        soft_temperature: ``None`` (official hard clamp) or the sigmoid window's edge width in
            hypothesis spacings.
        beta: smooth-L1 threshold (finite, ``>= 0``).

    The loss is a scalar of dtype at least float32 (see :func:`masked_smooth_l1`); pixels whose ground
    truth is NaN, infinite or ``<= 0`` are left out like masked-out pixels.

    Shape:
        - probability ``(B, D, H, W)``, hypotheses ``(B, D)``/``(B, D, H, W)``
        - lo, hi, depth_gt, mask ``(B, H, W)``; output: scalar

    Example:
        >>> loss = ClampRefinedDepthLoss()
        >>> p = torch.softmax(torch.randn(1, 8, 4, 4), 1)
        >>> L = torch.linspace(1, 8, 8).expand(1, 8)
        >>> lo, hi = torch.full((1, 4, 4), 2.0), torch.full((1, 4, 4), 6.0)
        >>> loss(p, L, lo, hi, torch.full((1, 4, 4), 4.0), torch.ones(1, 4, 4)).shape
        torch.Size([])
    """

    def __init__(self, eps: float = 1e-10, soft_temperature: Optional[float] = None, beta: float = 1.0) -> None:
        super().__init__()
        self.eps = check_nonnegative(eps, "eps")
        self.soft_temperature = check_nonnegative(soft_temperature, "soft_temperature", positive=True, optional=True)
        self.beta = check_nonnegative(beta, "beta")

    def forward(
        self,
        probability: torch.Tensor,
        hypotheses: torch.Tensor,
        lo: torch.Tensor,
        hi: torch.Tensor,
        depth_gt: torch.Tensor,
        mask: torch.Tensor,
    ) -> torch.Tensor:
        refined = clamp_refined_depth(probability, hypotheses, lo, hi, self.eps, self.soft_temperature)
        return masked_smooth_l1(refined, depth_gt, mask, self.beta)

    def extra_repr(self) -> str:
        return f"eps={self.eps}, soft_temperature={self.soft_temperature}"
