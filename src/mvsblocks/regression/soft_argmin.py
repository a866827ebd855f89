"""Soft-argmin depth regression (paper Eq. 3): from a logit, cost or probability volume to depth.

Convention:
    Volumes are ``(B, D, H, W)``; hypotheses are ``(B, D)`` planes or ``(B, D, H, W)`` per-pixel
    depths; depth and confidence maps are ``(B, H, W)``. The softmax runs in at least float32.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from mvsblocks.regression.confidence import photometric_confidence
from mvsblocks.validation import check_choice, check_dim_size, check_floating, check_shape
from mvsblocks.validation.options import check_number

__all__ = ["INPUTS", "SoftArgmin", "SoftArgminOutput", "depth_regression", "soft_argmin"]

#: what a :class:`SoftArgmin` input volume holds: softmax(x), softmax(-x), or already probabilities
INPUTS = ("logits", "cost", "probability")


class SoftArgminOutput(NamedTuple):
    """Result of :class:`SoftArgmin` / :func:`depth_regression`.

    Attributes:
        depth: ``(B, H, W)`` expected depth ``Σ_j P_j L_j``.
        confidence: ``(B, H, W)`` photometric confidence (see :func:`photometric_confidence`).
        probability: ``(B, D, H, W)`` the probability volume used.
    """

    depth: torch.Tensor
    confidence: torch.Tensor
    probability: torch.Tensor


def _validate(volume: torch.Tensor, hypotheses: torch.Tensor, name: str = "probability") -> None:
    check_shape(volume, name, ["B", "D", "H", "W"])
    check_shape(hypotheses, "hypotheses", ["B", "D"], ["B", "D", "H", "W"])
    check_floating(volume, name)
    check_floating(hypotheses, "hypotheses")
    check_dim_size(hypotheses, "hypotheses", 0, volume.shape[0], "B", name)
    check_dim_size(hypotheses, "hypotheses", 1, volume.shape[1], "D", name)
    if hypotheses.dim() == 4 and hypotheses.shape[-2:] != volume.shape[-2:]:
        raise ValueError(f"`hypotheses` {tuple(hypotheses.shape)} and `{name}` {tuple(volume.shape)} must share (H, W)")


def _check_input(input: str, temperature: float) -> None:
    check_choice(input, "input", INPUTS)
    check_number(temperature, "temperature", low=0.0)
    if input == "probability" and temperature != 1:
        raise ValueError(f'`temperature` must be 1 with input="probability" (it is used as is), got {temperature!r}')


def _expected(probability: torch.Tensor, hypotheses: torch.Tensor) -> torch.Tensor:
    values = hypotheses.view(*hypotheses.shape, 1, 1) if hypotheses.dim() == 2 else hypotheses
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


def depth_regression(
    volume: torch.Tensor, hypotheses: torch.Tensor, input: str = "logits", *, temperature: float = 1.0
) -> SoftArgminOutput:
    """Probability volume, soft-argmin depth and photometric confidence from a regularised volume.

    Args:
        volume: ``(B, D, H, W)``. ``input="logits"`` (the CasMVSNet convention, larger is more likely)
            softmaxes it over ``D``; ``"cost"`` softmaxes ``-volume``; ``"probability"`` uses it as is.
        hypotheses: ``(B, D)`` or ``(B, D, H, W)``.
        input: one of :data:`INPUTS`.
        temperature: ``T > 0``; the softmax takes ``volume / T`` (logits) or ``-volume / T`` (cost), so a
            raw matching cost (e.g. SAD in grey levels) can be given its scale: small ``T`` tends to the
            arg-min, large ``T`` to the mean of the hypotheses. ``"probability"`` input takes only ``T = 1``.

    Returns:
        :class:`SoftArgminOutput`; the probability is in at least float32.

    Raises:
        ValueError: ``temperature`` is not a finite number > 0, or is not 1 with ``input="probability"``.

    Example:
        >>> out = depth_regression(torch.tensor([[[[0.0]], [[9.0]]]]), torch.tensor([[1.0, 2.0]]))
        >>> round(float(out.depth), 3)
        2.0
        >>> cost = torch.tensor([[[[1.0]], [[2.0]]]])  # plane 1 is cheaper by one unit of cost
        >>> [round(float(depth_regression(cost, torch.tensor([[1.0, 2.0]]), "cost", temperature=t).depth), 3)
        ...  for t in (0.1, 1.0, 10.0)]
        [1.0, 1.269, 1.475]
    """
    _check_input(input, temperature)
    _validate(volume, hypotheses, "volume")
    if input == "probability":
        probability = volume
    else:
        volume = volume.to(torch.promote_types(volume.dtype, torch.float32))
        scores = volume if input == "logits" else -volume
        probability = F.softmax(scores if temperature == 1 else scores / temperature, dim=1)
    return SoftArgminOutput(_expected(probability, hypotheses), photometric_confidence(probability), probability)


class SoftArgmin(nn.Module):
    """Soft-argmin regression with photometric confidence (module form of :func:`depth_regression`).

    Args:
        input: what the input volume holds: ``"logits"`` (default, softmax over ``D``), ``"cost"``
            (softmax of the negated volume) or ``"probability"`` (used as is).
        temperature: ``T > 0`` dividing the logits or the negated cost before the softmax (see
            :func:`depth_regression`); 1 for ``"probability"``.

    Shape:
        - input: ``(B, D, H, W)``; hypotheses ``(B, D)`` or ``(B, D, H, W)``
        - output: :class:`SoftArgminOutput` of ``(B, H, W)``, ``(B, H, W)``, ``(B, D, H, W)``

    Example:
        >>> out = SoftArgmin()(torch.randn(2, 8, 4, 5), torch.linspace(1, 2, 8).expand(2, 8))
        >>> out.depth.shape, out.confidence.shape
        (torch.Size([2, 4, 5]), torch.Size([2, 4, 5]))
    """

    def __init__(self, input: str = "logits", *, temperature: float = 1.0) -> None:
        super().__init__()
        if not isinstance(input, str):
            raise TypeError(f"`input` must be one of {INPUTS}, got {input!r} ({type(input).__name__})")
        _check_input(input, temperature)
        self.input = input
        self.temperature = float(temperature)

    def forward(self, volume: torch.Tensor, hypotheses: torch.Tensor) -> SoftArgminOutput:
        return depth_regression(volume, hypotheses, self.input, temperature=self.temperature)

    def extra_repr(self) -> str:
        return f"input={self.input!r}" + ("" if self.temperature == 1 else f", temperature={self.temperature:g}")
