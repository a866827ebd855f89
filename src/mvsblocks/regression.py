"""Depth regression: soft-argmin (paper Eq. 3) and the photometric confidence.

Convention:
    ``probability (B, D, H, W)`` sums to 1 over ``D``; hypotheses are ``(B, D)`` planes or
    ``(B, D, H, W)`` per-pixel depths; depth maps are ``(B, H, W)``.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from mvsblocks._checks import check_dim_size, check_floating, check_shape

__all__ = [
    "SoftArgmin",
    "SoftArgminOutput",
    "photometric_confidence",
    "soft_argmin",
    "soft_argmin_from_cost",
]


class SoftArgminOutput(NamedTuple):
    """Result of :class:`SoftArgmin`.

    Attributes:
        depth: ``(B, H, W)`` expected depth ``Σ_j P_j L_j``.
        confidence: ``(B, H, W)`` photometric confidence (see :func:`photometric_confidence`).
        probability: ``(B, D, H, W)`` the probability volume used.
    """

    depth: torch.Tensor
    confidence: torch.Tensor
    probability: torch.Tensor


def _validate(probability: torch.Tensor, hypotheses: torch.Tensor) -> None:
    check_shape(probability, "probability", ["B", "D", "H", "W"])
    check_shape(hypotheses, "hypotheses", ["B", "D"], ["B", "D", "H", "W"])
    check_floating(probability, "probability")
    check_floating(hypotheses, "hypotheses")
    check_dim_size(hypotheses, "hypotheses", 0, probability.shape[0], "B", "probability")
    check_dim_size(hypotheses, "hypotheses", 1, probability.shape[1], "D", "probability")
    if hypotheses.dim() == 4 and hypotheses.shape[-2:] != probability.shape[-2:]:
        raise ValueError(
            f"`hypotheses` {tuple(hypotheses.shape)} and `probability` {tuple(probability.shape)} must share (H, W)"
        )


def _expected(probability: torch.Tensor, values: torch.Tensor) -> torch.Tensor:
    if values.dim() <= 2:
        values = values.view(*values.shape, 1, 1) if values.dim() == 2 else values.view(1, -1, 1, 1)
    return torch.sum(probability * values, dim=1)


def soft_argmin(probability: torch.Tensor, hypotheses: torch.Tensor) -> torch.Tensor:
    """Expected depth ``Σ_j P_j · L_j`` (paper Eq. 3).

    Args:
        probability: ``(B, D, H, W)``, summing to 1 over ``D``.
        hypotheses: ``(B, D)`` or ``(B, D, H, W)``.

    Returns:
        Depth ``(B, H, W)``.

    Example:
        >>> p = torch.zeros(1, 4, 2, 2); p[:, 2] = 1.0
        >>> soft_argmin(p, torch.tensor([[1.0, 2.0, 3.0, 4.0]]))
        tensor([[[3., 3.],
                 [3., 3.]]])
    """
    _validate(probability, hypotheses)
    return _expected(probability, hypotheses)


def photometric_confidence(probability: torch.Tensor) -> torch.Tensor:
    """The official CasMVSNet/DDR-Net photometric confidence.

    With ``j = floor(Σ_j P_j · j)`` clamped to ``[0, D-1]``, it is the probability mass
    ``P_{j-1} + P_j + P_{j+1} + P_{j+2}``, where terms outside ``[0, D-1]`` count as 0.

    Args:
        probability: ``(B, D, H, W)``.

    Returns:
        Confidence ``(B, H, W)`` in ``[0, 1]`` (no gradient).

    Example:
        >>> p = torch.zeros(1, 6, 1, 1); p[:, 0] = 0.5; p[:, 3] = 0.5  # expected index 1.5 -> j = 1
        >>> photometric_confidence(p).flatten()
        tensor([1.])
    """
    check_shape(probability, "probability", ["B", "D", "H", "W"])
    check_floating(probability, "probability")
    with torch.no_grad():
        D = probability.shape[1]
        index = torch.arange(D, device=probability.device, dtype=probability.dtype)
        j = _expected(probability, index).long().clamp(0, D - 1).unsqueeze(1)  # (B, 1, H, W)
        padded = F.pad(probability, (0, 0, 0, 0, 1, 2))  # index i of `padded` is P_{i-1}
        mass = sum(torch.gather(padded, 1, j + offset) for offset in range(4))
        return mass.squeeze(1)


def soft_argmin_from_cost(cost: torch.Tensor, hypotheses: torch.Tensor, *, logits: bool = True) -> SoftArgminOutput:
    """Softmax over ``D`` then soft-argmin and confidence.

    Args:
        cost: ``(B, D, H, W)`` regularised cost. With ``logits=True`` (the CasMVSNet convention) larger
            is more likely (``softmax(cost)``); with ``logits=False`` it is a cost (``softmax(-cost)``).
        hypotheses: ``(B, D)`` or ``(B, D, H, W)``.

    Returns:
        :class:`SoftArgminOutput`.
    """
    _validate(cost, hypotheses)
    probability = F.softmax(cost if logits else -cost, dim=1)
    return SoftArgminOutput(_expected(probability, hypotheses), photometric_confidence(probability), probability)


class SoftArgmin(nn.Module):
    """Soft-argmin regression with photometric confidence.

    Args:
        from_logits: the input is a regularised cost/logit volume to softmax over ``D`` (default);
            ``False`` means the input already is a probability volume.
        logits: with ``from_logits``, ``True`` softmaxes ``cost`` and ``False`` softmaxes ``-cost``.

    Shape:
        - input: ``(B, D, H, W)``; hypotheses ``(B, D)`` or ``(B, D, H, W)``
        - output: :class:`SoftArgminOutput` of ``(B, H, W)``, ``(B, H, W)``, ``(B, D, H, W)``

    Example:
        >>> out = SoftArgmin()(torch.randn(2, 8, 4, 5), torch.linspace(1, 2, 8).expand(2, 8))
        >>> out.depth.shape, out.confidence.shape
        (torch.Size([2, 4, 5]), torch.Size([2, 4, 5]))
    """

    def __init__(self, from_logits: bool = True, logits: bool = True) -> None:
        super().__init__()
        self.from_logits = from_logits
        self.logits = logits

    def forward(self, volume: torch.Tensor, hypotheses: torch.Tensor) -> SoftArgminOutput:
        if self.from_logits:
            return soft_argmin_from_cost(volume, hypotheses, logits=self.logits)
        depth = soft_argmin(volume, hypotheses)
        return SoftArgminOutput(depth, photometric_confidence(volume), volume)

    def extra_repr(self) -> str:
        return f"from_logits={self.from_logits}, logits={self.logits}"
