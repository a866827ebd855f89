"""Convolution + normalisation + activation blocks with injectable layers (timm style).

Each block has children ``conv`` and ``bn`` (the norm layer, named as in the official checkpoints) and
an activation; convolutions carry a bias only when there is no norm layer. ``in_channels`` and
``out_channels`` are exposed.
"""

from __future__ import annotations

from typing import Any, Callable, Optional, Union

import torch
from torch import nn

__all__ = [
    "ConvNormAct2d",
    "ConvNormAct3d",
    "ConvTransposeNormAct2d",
    "ConvTransposeNormAct3d",
    "LayerFactory",
]

LayerFactory = Callable[..., nn.Module]
_Int = Union[int, tuple[int, ...]]
_DEFAULT_NORM: Any = object()  # sentinel: the block's BatchNorm of matching dimension


def _act(act_layer: Optional[LayerFactory]) -> nn.Module:
    if act_layer is None:
        return nn.Identity()
    try:
        return act_layer(inplace=True)
    except TypeError:  # activations without an `inplace` argument (GELU, SiLU variants, ...)
        return act_layer()


class _ConvNormAct(nn.Module):
    conv_type: type[nn.Module] = nn.Conv2d
    default_norm: type[nn.Module] = nn.BatchNorm2d

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        kernel_size: _Int = 3,
        stride: _Int = 1,
        padding: Optional[_Int] = None,
        norm_layer: Optional[LayerFactory] = _DEFAULT_NORM,
        act_layer: Optional[LayerFactory] = nn.ReLU,
        **conv_kwargs,
    ) -> None:
        super().__init__()
        if norm_layer is _DEFAULT_NORM:
            norm_layer = self.default_norm
        if padding is None:
            padding = kernel_size // 2 if isinstance(kernel_size, int) else tuple(k // 2 for k in kernel_size)
        self.in_channels = in_channels
        self.out_channels = out_channels
        self.conv = self.conv_type(
            in_channels,
            out_channels,
            kernel_size,
            stride=stride,
            padding=padding,
            bias=norm_layer is None,
            **conv_kwargs,
        )
        self.bn = norm_layer(out_channels) if norm_layer is not None else nn.Identity()
        self.act = _act(act_layer)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.bn(self.conv(x)))


class ConvNormAct2d(_ConvNormAct):
    """``Conv2d → norm → activation``; ``(B, C_in, H, W) → (B, C_out, H', W')``.

    Args:
        in_channels, out_channels: channel counts.
        kernel_size, stride, padding: as for :class:`torch.nn.Conv2d` (padding defaults to ``k // 2``).
        norm_layer: a factory ``norm_layer(num_features)`` (default: BatchNorm of the block's dimension);
            ``None`` for none (then the conv has a bias).
        act_layer: a factory such as ``nn.ReLU``; ``None`` for none.

    Example:
        >>> ConvNormAct2d(3, 8, 5, stride=2)(torch.rand(1, 3, 32, 32)).shape
        torch.Size([1, 8, 16, 16])
    """

    conv_type = nn.Conv2d
    default_norm = nn.BatchNorm2d


class ConvNormAct3d(_ConvNormAct):
    """``Conv3d → norm → activation``; ``(B, C_in, D, H, W) → (B, C_out, D', H', W')``.

    Example:
        >>> ConvNormAct3d(4, 8, stride=2)(torch.rand(1, 4, 8, 16, 16)).shape
        torch.Size([1, 8, 4, 8, 8])
    """

    conv_type = nn.Conv3d
    default_norm = nn.BatchNorm3d


class ConvTransposeNormAct2d(_ConvNormAct):
    """``ConvTranspose2d → norm → activation`` (pass ``output_padding=1`` for an exact 2× upsampling).

    Example:
        >>> ConvTransposeNormAct2d(8, 4, stride=2, output_padding=1)(torch.rand(1, 8, 8, 8)).shape
        torch.Size([1, 4, 16, 16])
    """

    conv_type = nn.ConvTranspose2d
    default_norm = nn.BatchNorm2d


class ConvTransposeNormAct3d(_ConvNormAct):
    """``ConvTranspose3d → norm → activation``; the 3D U-Net's decoder block.

    Example:
        >>> ConvTransposeNormAct3d(16, 8, stride=2, output_padding=1)(torch.rand(1, 16, 4, 8, 8)).shape
        torch.Size([1, 8, 8, 16, 16])
    """

    conv_type = nn.ConvTranspose3d
    default_norm = nn.BatchNorm3d
