"""The FPN feature extractor of CasMVSNet / DDR-Net (paper Sec. 3.1).

For ``num_stages = 3`` and ``base_channels = 8`` it gives 32, 16 and 8 channels at 1/4, 1/2 and 1 of
the image, with parameter names identical to the official checkpoints (``conv0.0.conv.weight``, ...,
``out1``, ``inner1``, ``inner2``, ``out2``, ``out3``).
"""

from __future__ import annotations

from typing import Optional

import torch
import torch.nn.functional as F
from torch import nn

from mvsblocks.interfaces import FeatureNet
from mvsblocks.nn.kernels import apply_conv
from mvsblocks.nn.layers import ConvNormAct2d, LayerFactory

__all__ = ["FeaturePyramid"]


class FeaturePyramid(nn.Module, FeatureNet):
    """A top-down feature pyramid over a stride-2 encoder.

    Encoder level 0 is two 3×3 convs at full resolution; level ``i >= 1`` is a 5×5 stride-2 conv and two
    3×3 convs with ``base_channels · 2^i`` channels. The decoder starts from the coarsest level
    (``out1``, a 1×1 conv) and, for each finer level, adds a nearest-upsampled copy to a 1×1 lateral
    conv of the encoder (``inner{i}``), then a 3×3 output conv (``out{i+1}``).

    Args:
        base_channels: channels of the full-resolution level (8 in the paper).
        num_stages: pyramid levels ``N``; the coarsest is at stride ``2^(N-1)``.
        in_channels: image channels.
        norm_layer: injectable normalisation layer factory of the encoder blocks.
        act_layer: injectable activation layer factory of the encoder blocks.

    Attributes:
        out_channels: per-level channels, coarse to fine (``[32, 16, 8]``).
        strides: per-level strides, coarse to fine (``[4, 2, 1]``).
        feature_info: timm-style ``[{"num_chs": c, "reduction": s}, ...]``.

    Shape:
        - input: ``(B, 3, H, W)`` with ``H, W`` divisible by ``2^(N-1)``
        - output: tuple of ``(B, out_channels[i], H / strides[i], W / strides[i])``, coarse first

    Example:
        >>> fpn = FeaturePyramid()
        >>> [tuple(f.shape) for f in fpn(torch.rand(1, 3, 64, 96))]
        [(1, 32, 16, 24), (1, 16, 32, 48), (1, 8, 64, 96)]
    """

    def __init__(
        self,
        base_channels: int = 8,
        num_stages: int = 3,
        in_channels: int = 3,
        norm_layer: Optional[LayerFactory] = nn.BatchNorm2d,
        act_layer: Optional[LayerFactory] = nn.ReLU,
    ) -> None:
        super().__init__()
        if num_stages < 1:
            raise ValueError(f"`num_stages` must be >= 1, got {num_stages}")
        self.num_stages = num_stages
        self.in_channels = in_channels
        blocks = {"norm_layer": norm_layer, "act_layer": act_layer}
        widths = [base_channels * 2**i for i in range(num_stages)]
        self.conv0 = nn.Sequential(
            ConvNormAct2d(in_channels, widths[0], 3, **blocks), ConvNormAct2d(widths[0], widths[0], 3, **blocks)
        )
        for level in range(1, num_stages):
            setattr(
                self,
                f"conv{level}",
                nn.Sequential(
                    ConvNormAct2d(widths[level - 1], widths[level], 5, stride=2, **blocks),
                    ConvNormAct2d(widths[level], widths[level], 3, **blocks),
                    ConvNormAct2d(widths[level], widths[level], 3, **blocks),
                ),
            )
        top = widths[-1]
        self.out1 = nn.Conv2d(top, top, 1, bias=False)
        for i in range(1, num_stages):
            level = num_stages - 1 - i
            setattr(self, f"inner{i}", nn.Conv2d(widths[level], top, 1, bias=True))
            setattr(self, f"out{i + 1}", nn.Conv2d(top, widths[level], 3, padding=1, bias=False))
        self.out_channels = widths[::-1]
        self.strides = [2 ** (num_stages - 1 - i) for i in range(num_stages)]
        self.feature_info = [{"num_chs": c, "reduction": s} for c, s in zip(self.out_channels, self.strides)]

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, ...]:
        encoded = [self.conv0(images)]
        for level in range(1, self.num_stages):
            encoded.append(getattr(self, f"conv{level}")(encoded[-1]))
        intra = encoded[-1]
        outputs = [apply_conv(self.out1, intra)]
        for i in range(1, self.num_stages):
            lateral = apply_conv(getattr(self, f"inner{i}"), encoded[self.num_stages - 1 - i])
            upsampled = F.interpolate(intra, scale_factor=2.0, mode="nearest")
            # in place (nearest upsampling keeps nothing for its backward): the finest level's 4·base channels
            # are the FPN's largest tensors
            intra = upsampled.add_(lateral)
            del lateral, upsampled
            outputs.append(apply_conv(getattr(self, f"out{i + 1}"), intra))
        return tuple(outputs)
