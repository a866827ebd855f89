"""The 3D U-Net cost regulariser of MVSNet / CasMVSNet / DDR-Net (paper Sec. 3.2).

Three stride-2 levels (``base → 2·base → 4·base → 8·base``) and three transposed-conv decoder blocks
with additive skips. Parameter names equal the official checkpoints' (``conv0`` ... ``conv6``,
``conv7``, ``conv9``, ``conv11``, ``prob``).
"""

from __future__ import annotations

from typing import Optional

import torch
from torch import nn

from mvsblocks.interfaces import StreamableRegularizer
from mvsblocks.nn.kernels import apply_conv
from mvsblocks.nn.layers import ConvNormAct3d, ConvTransposeNormAct3d, LayerFactory

__all__ = ["CostRegularizer3d"]


class CostRegularizer3d(nn.Module, StreamableRegularizer):
    """3D U-Net that turns a cost volume into one logit per hypothesis.

    Args:
        in_channels: cost-volume channels ``C``.
        base_channels: width of the first level (8 in the paper).
        norm_layer: injectable normalisation layer factory (``nn.BatchNorm3d`` by default).
        act_layer: injectable activation layer factory (``nn.ReLU`` by default).

    Shape:
        - input: ``(B, C, D, H, W)`` with ``D``, ``H`` and ``W`` divisible by 8
        - output: ``(B, 1, D, H, W)`` logits

    Example:
        >>> CostRegularizer3d(16)(torch.rand(1, 16, 8, 16, 24)).shape
        torch.Size([1, 1, 8, 16, 24])
    """

    #: ``"plain"`` as built; :func:`mvsblocks.nn.set_kernels` converts it (rows-banded last decoder block)
    kernels: str = "plain"

    def __init__(
        self,
        in_channels: int,
        base_channels: int = 8,
        norm_layer: Optional[LayerFactory] = nn.BatchNorm3d,
        act_layer: Optional[LayerFactory] = nn.ReLU,
    ) -> None:
        super().__init__()
        b = base_channels
        blocks = {"norm_layer": norm_layer, "act_layer": act_layer}
        up = {"stride": 2, "padding": 1, "output_padding": 1, **blocks}
        self.in_channels = in_channels
        self.out_channels = 1
        self.conv0 = ConvNormAct3d(in_channels, b, **blocks)
        self.conv1 = ConvNormAct3d(b, 2 * b, stride=2, **blocks)
        self.conv2 = ConvNormAct3d(2 * b, 2 * b, **blocks)
        self.conv3 = ConvNormAct3d(2 * b, 4 * b, stride=2, **blocks)
        self.conv4 = ConvNormAct3d(4 * b, 4 * b, **blocks)
        self.conv5 = ConvNormAct3d(4 * b, 8 * b, stride=2, **blocks)
        self.conv6 = ConvNormAct3d(8 * b, 8 * b, **blocks)
        self.conv7 = ConvTransposeNormAct3d(8 * b, 4 * b, **up)
        self.conv9 = ConvTransposeNormAct3d(4 * b, 2 * b, **up)
        self.conv11 = ConvTransposeNormAct3d(2 * b, b, **up)
        self.prob = nn.Conv3d(b, 1, 3, padding=1, bias=False)

    def forward(self, volume: torch.Tensor) -> torch.Tensor:
        return self.decode(self.conv0(volume))

    def first_block(self) -> ConvNormAct3d:
        """``conv0``, the block a cost volume may be streamed through (:mod:`mvsblocks.cost.fused`)."""
        return self.conv0

    def decode(self, conv0: torch.Tensor) -> torch.Tensor:
        """Everything after ``conv0``: ``(B, base, D, H, W) → (B, 1, D, H, W)``.

        When nothing needs a gradient the skip additions run in place and each skip is released as soon as
        it is used. Converted to ``"fast"`` (:func:`mvsblocks.nn.set_kernels`), the last decoder block is
        also computed a band of rows at a time and added into ``conv0`` in place
        (:meth:`ConvTransposeNormAct3d.forward_rows`), so the upsampled full-resolution volume never
        exists whole (``conv0`` is then overwritten).
        """
        conv2 = self.conv2(self.conv1(conv0))
        conv4 = self.conv4(self.conv3(conv2))
        x = self.conv6(self.conv5(conv4))
        if x.requires_grad:  # autograd keeps the activations: add out of place
            x = conv4 + self.conv7(x)
            x = conv2 + self.conv9(x)
            x = conv0 + self.conv11(x)
            return apply_conv(self.prob, x)
        x = self.conv7(x).add_(conv4)
        del conv4
        x = self.conv9(x).add_(conv2)
        del conv2
        if self.kernels == "fast" and self.conv11.can_slice_rows():
            rows = conv0.shape[3]
            step = max(16, 2 * (rows // 16))  # about eight bands of rows, each with one extra output row
            for start in range(0, rows, step):
                stop = min(start + step, rows)
                conv0[:, :, :, start:stop] += self.conv11.forward_rows(x, start, stop)
            return apply_conv(self.prob, conv0)
        x = self.conv11(x).add_(conv0)
        del conv0
        return apply_conv(self.prob, x)
