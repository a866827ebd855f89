"""Convolution + normalisation + activation blocks with injectable layers (timm style).

Each block has children ``conv`` and ``bn`` (the norm layer, named as in the official checkpoints) and
an activation; convolutions carry a bias only when there is no norm layer. ``in_channels`` and
``out_channels`` are exposed.
"""

from __future__ import annotations

from typing import Any, Callable, Optional, Union

import torch
from torch import nn
from torch.nn.modules.batchnorm import _BatchNorm

from mvsblocks.interfaces import DepthLocalBlock
from mvsblocks.nn.kernels import convolve, explicit_padding

__all__ = [
    "ConvNormAct2d",
    "ConvNormAct3d",
    "ConvNormActNd",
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


class ConvNormActNd(nn.Module):
    """Base of the ``Conv → norm → activation`` blocks; subclasses set ``conv_type`` and ``default_norm``."""

    conv_type: type[nn.Module] = nn.Conv2d
    default_norm: type[nn.Module] = nn.BatchNorm2d
    #: ``"plain"`` as built; :func:`mvsblocks.nn.set_kernels` converts the block (and its convolution)
    kernels: str = "plain"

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
        return self._apply_block(x, None)

    def _apply_block(self, x: torch.Tensor, padding: Optional[tuple[int, ...]]) -> torch.Tensor:
        """The block with the convolution's padding replaced by ``padding`` (when given).

        The convolution runs on the kernel :func:`mvsblocks.nn.set_kernels` gave it; converted to
        ``"fast"``, an eval-mode BatchNorm is folded into it (:meth:`folded_parameters`).
        """
        if padding is None:
            x, padding = explicit_padding(self.conv, x)
        if self.kernels == "fast" and self.folds():
            weight, bias = self.folded_parameters()
            return self.act(convolve(self.conv, x, weight, bias, padding))
        return self.act(self.bn(convolve(self.conv, x, self.conv.weight, self.conv.bias, padding)))

    def folds(self) -> bool:
        """Whether the fast form folds the norm into the convolution now: an eval-mode BatchNorm with
        running statistics (``bn(conv(x))`` is then the convolution with rescaled weights and a bias,
        which saves passes over the output), in float32 or float64 (half-precision weights would round the
        rescaled ones). The ``"plain"`` form never folds."""
        bn = self.bn
        folding = isinstance(bn, _BatchNorm) and not bn.training and bn.running_mean is not None
        return folding and self.conv.weight.dtype in (torch.float32, torch.float64)

    def is_depth_local(self) -> bool:
        """Whether output depth plane ``d`` reads only input planes ``d-1 .. d+1`` in the current mode.

        True for a 3D, 3-deep, stride-1, dilation-1, zero-padded-by-1 convolution without groups whose
        norm is none or an eval-mode BatchNorm (a training-mode or group norm would see only a chunk).
        """
        conv, norm = self.conv, self.bn
        if not isinstance(conv, nn.Conv3d) or conv.groups != 1 or conv.padding_mode != "zeros":
            return False
        shape_ok = conv.kernel_size[0] == 3 and conv.padding[0] == 1
        shape_ok = shape_ok and conv.stride == (1, 1, 1) and conv.dilation == (1, 1, 1)
        norm_ok = isinstance(norm, nn.Identity) or (isinstance(norm, _BatchNorm) and not norm.training)
        return shape_ok and norm_ok

    def forward_depth_window(self, window: torch.Tensor) -> torch.Tensor:
        """The block without depth padding: ``(B, C_in, n + 2, H, W) → (B, C_out, n, H, W)``.

        Streams a volume through a depth-local block (:meth:`is_depth_local`) a few planes at a time;
        the caller supplies the depth neighbours (or zero planes at the volume's ends).
        """
        return self._apply_block(window, (0, *self.conv.padding[1:]))

    def folded_parameters(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(weight, bias)`` of the convolution with the eval-mode BatchNorm folded in."""
        bn, conv = self.bn, self.conv
        scale = torch.rsqrt(bn.running_var + bn.eps)
        if bn.weight is not None:
            scale = scale * bn.weight
        shift = -bn.running_mean * scale
        if bn.bias is not None:
            shift = shift + bn.bias
        if conv.bias is not None:
            shift = shift + conv.bias * scale
        axis = 1 if isinstance(conv, nn.modules.conv._ConvTransposeNd) else 0
        shape = [1] * conv.weight.dim()
        shape[axis] = -1
        return conv.weight * scale.view(shape), shift


class ConvNormAct2d(ConvNormActNd):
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


class ConvNormAct3d(ConvNormActNd, DepthLocalBlock):
    """``Conv3d → norm → activation``; ``(B, C_in, D, H, W) → (B, C_out, D', H', W')``.

    Example:
        >>> ConvNormAct3d(4, 8, stride=2)(torch.rand(1, 4, 8, 16, 16)).shape
        torch.Size([1, 8, 4, 8, 8])
    """

    conv_type = nn.Conv3d
    default_norm = nn.BatchNorm3d


class ConvTransposeNormAct2d(ConvNormActNd):
    """``ConvTranspose2d → norm → activation`` (pass ``output_padding=1`` for an exact 2× upsampling).

    Example:
        >>> ConvTransposeNormAct2d(8, 4, stride=2, output_padding=1)(torch.rand(1, 8, 8, 8)).shape
        torch.Size([1, 4, 16, 16])
    """

    conv_type = nn.ConvTranspose2d
    default_norm = nn.BatchNorm2d


class ConvTransposeNormAct3d(ConvNormActNd):
    """``ConvTranspose3d → norm → activation``; the 3D U-Net's decoder block.

    Example:
        >>> ConvTransposeNormAct3d(16, 8, stride=2, output_padding=1)(torch.rand(1, 16, 4, 8, 8)).shape
        torch.Size([1, 8, 8, 16, 16])
    """

    conv_type = nn.ConvTranspose3d
    default_norm = nn.BatchNorm3d

    def can_slice_rows(self) -> bool:
        """Whether :meth:`forward_rows` applies: a 2× upsampling in height (kernel 3, stride 2, padding 1,
        output padding 1, no groups or dilation) with no norm or an eval-mode BatchNorm."""
        conv, norm = self.conv, self.bn
        shape_ok = (conv.kernel_size[1], conv.stride[1], conv.padding[1], conv.output_padding[1]) == (3, 2, 1, 1)
        shape_ok = shape_ok and conv.groups == 1 and conv.dilation[1] == 1 and conv.padding_mode == "zeros"
        norm_ok = isinstance(norm, nn.Identity) or (isinstance(norm, _BatchNorm) and not norm.training)
        return shape_ok and norm_ok

    def forward_rows(self, x: torch.Tensor, start: int, stop: int) -> torch.Tensor:
        """Output rows ``start:stop`` of :meth:`forward` (both even), from the input rows they need.

        ``(B, C_in, D, H, W) → (B, C_out, 2D, stop - start, 2W)``; lets a decoder add its skip a band of
        rows at a time instead of materialising the whole upsampled volume (see :meth:`can_slice_rows`).
        Output row ``o`` reads input rows ``(o - 1) / 2 .. (o + 1) / 2``, so the band convolves input rows
        ``start / 2 .. stop / 2`` with the block's own padding (the fastest oneDNN case) and keeps its first
        ``stop - start`` output rows (only the last one of its ``stop - start + 2`` lacks an input row).

        Raises:
            ValueError: ``start`` or ``stop`` odd or outside ``[0, 2H]``.
        """
        limit = 2 * x.shape[3]
        if start % 2 or stop % 2 or not 0 <= start < stop <= limit:
            raise ValueError(f"`start`, `stop` must be even with 0 <= start < stop <= {limit}, got {start}, {stop}")
        band = x[:, :, :, start // 2 : min(stop // 2 + 1, x.shape[3])]
        return self._apply_block(band, None)[:, :, :, : stop - start]
