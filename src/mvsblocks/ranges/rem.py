"""The range estimation module (REM) of DDR-Net (paper Sec. 3.3 and the supplementary table).

Convention:
    The input is the previous stage's probability volume ``(B, D_prev, H, W)`` with ``D`` as channels,
    detached by default; the output is the uncertainty map ``C (B, H, W)``.
"""

from __future__ import annotations

from typing import Optional

import torch
from torch import nn

from mvsblocks.nn.layers import ConvNormAct2d, LayerFactory
from mvsblocks.validation import check_shape

__all__ = ["REM", "RangeEstimationModule"]


def _valid_for_one_channel(norm_layer: Optional[LayerFactory]) -> bool:
    """Whether ``norm_layer(1)`` builds (``GroupNorm(4, 1)`` does not: 1 channel in 4 groups)."""
    if norm_layer is None:
        return False
    try:
        norm_layer(1)
    except (ValueError, TypeError, RuntimeError):
        return False
    return True


class RangeEstimationModule(nn.Module):
    """Five 3×3 conv blocks ``D_prev → 16 → 32 → 32 → 16 → 1`` and a sigmoid.

    Args:
        in_channels: ``D_prev``, the previous stage's number of hypotheses.
        base_channels: width unit (8 gives 16/32/32/16 as in the paper).
        plain_last: ``False`` (default, official-compatible) keeps conv+BN+ReLU in the last layer,
            so ``C`` lies in ``[0.5, 1)``. ``True`` makes the last layer a plain conv with bias, so
            ``C`` spans ``(0, 1)``; its ``conv4`` weights then do not load from official checkpoints.
        detach: detach the input probability volume (the official behaviour).
        norm_layer: injectable normalisation layer factory ``norm_layer(num_channels)`` of the conv blocks.
            The 1-channel last block gets it only where it is valid for one channel (BatchNorm, or
            ``GroupNorm`` with one group): a factory that cannot be built for one channel, such as
            ``partial(nn.GroupNorm, 4)``, normalises the first four blocks and the last conv has a bias.
        act_layer: injectable activation layer factory of the conv blocks.

    Shape:
        - input: ``(B, D_prev, H, W)``
        - output: ``(B, H, W)``

    Example:
        >>> rem = RangeEstimationModule(48).eval()
        >>> c = rem(torch.softmax(torch.randn(2, 48, 16, 20), dim=1))
        >>> c.shape, bool(c.min() >= 0.5)
        (torch.Size([2, 16, 20]), True)
        >>> from functools import partial
        >>> RangeEstimationModule(48, norm_layer=partial(nn.GroupNorm, 4))(torch.rand(2, 48, 8, 8)).shape
        torch.Size([2, 8, 8])
    """

    def __init__(
        self,
        in_channels: int,
        base_channels: int = 8,
        plain_last: bool = False,
        detach: bool = True,
        norm_layer: Optional[LayerFactory] = nn.BatchNorm2d,
        act_layer: Optional[LayerFactory] = nn.ReLU,
    ) -> None:
        super().__init__()
        widths = [in_channels, 2 * base_channels, 4 * base_channels, 4 * base_channels, 2 * base_channels]
        blocks = {"norm_layer": norm_layer, "act_layer": act_layer}
        self.in_channels = in_channels
        self.out_channels = 1
        self.plain_last = plain_last
        self.detach = detach
        for index in range(4):
            setattr(self, f"conv{index}", ConvNormAct2d(widths[index], widths[index + 1], 3, **blocks))
        if plain_last:
            self.conv4 = nn.Conv2d(widths[-1], 1, 3, padding=1, bias=True)
        else:
            last_norm = norm_layer if _valid_for_one_channel(norm_layer) else None
            self.conv4 = ConvNormAct2d(widths[-1], 1, 3, norm_layer=last_norm, act_layer=act_layer)
        self.sigmoid = nn.Sigmoid()

    def forward(self, probability: torch.Tensor) -> torch.Tensor:
        check_shape(probability, "probability", ["B", str(self.in_channels), "H", "W"])
        x = probability.detach() if self.detach else probability
        for index in range(5):
            x = getattr(self, f"conv{index}")(x)
        return self.sigmoid(x).squeeze(1)

    def extra_repr(self) -> str:
        return f"in_channels={self.in_channels}, plain_last={self.plain_last}, detach={self.detach}"


REM = RangeEstimationModule
