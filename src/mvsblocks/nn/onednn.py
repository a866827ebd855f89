"""Inference convolutions through oneDNN on the CPU, for large inputs.

PyTorch routes a batch-1 3D convolution to its slow native kernel whenever ``N·C·D·H <= 20480``,
whatever ``W`` is, which covers most layers of a 3D U-Net on DTU-sized volumes (a 10× slowdown).
Without autograd, on float32 CPU tensors of at least :data:`MIN_ELEMENTS` elements, these helpers call
oneDNN directly (``mkldnn::_convolution_pointwise`` and its transposed twin, the kernels that
``torch.compile`` uses on the CPU), optionally with a fused ReLU. Smaller inputs keep PyTorch's own
choice, so small problems — like the official golden vectors — keep the official numbers exactly.
"""

from __future__ import annotations

from typing import Optional

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["MIN_ELEMENTS", "conv_forward", "use_onednn"]

#: inputs below this many elements use PyTorch's default backend choice
MIN_ELEMENTS = 1 << 22


def use_onednn(x: torch.Tensor, weight: torch.Tensor) -> bool:
    """Whether :func:`conv_forward` sends this convolution to oneDNN."""
    return (
        not torch.is_grad_enabled()
        and x.device.type == "cpu"
        and x.dtype == torch.float32
        and weight.dtype == torch.float32
        and x.layout == torch.strided
        and x.numel() >= MIN_ELEMENTS
        and torch.backends.mkldnn.is_available()
        and torch.backends.mkldnn.enabled
        and not torch.compiler.is_compiling()
    )


def conv_forward(
    conv: nn.Module,
    x: torch.Tensor,
    weight: torch.Tensor,
    bias: Optional[torch.Tensor],
    relu: bool = False,
    padding: Optional[tuple[int, ...]] = None,
    allow_onednn: bool = True,
) -> torch.Tensor:
    """``conv``'s operation (regular or transposed, 2D or 3D) with the given weight and bias.

    Args:
        conv: the ``nn.ConvNd`` / ``nn.ConvTransposeNd`` whose hyper-parameters apply.
        x: the input.
        weight, bias: the parameters to use (e.g. with a folded norm).
        relu: apply ReLU (fused into the oneDNN call when it is used).
        padding: override the padding (used to stream depth chunks).
        allow_onednn: ``False`` always keeps PyTorch's own backend choice.
    """
    padding = tuple(conv.padding) if padding is None else tuple(padding)
    transposed = isinstance(conv, nn.modules.conv._ConvTransposeNd)
    layout = _channels_last(x)
    if allow_onednn and use_onednn(x, weight):
        # oneDNN convolves channels-last tensors in place of layout; any other input costs it two
        # full-size reorder copies, more than converting once here
        x = x.contiguous(memory_format=layout)
        attr = "relu" if relu else "none"
        if transposed:
            return torch.ops.mkldnn._convolution_transpose_pointwise(
                x, weight, bias, padding, conv.output_padding, conv.stride, conv.dilation, conv.groups, attr, [], None
            )
        return torch.ops.mkldnn._convolution_pointwise(
            x, weight, bias, padding, conv.stride, conv.dilation, conv.groups, attr, [], None
        )
    if transposed:
        fn = F.conv_transpose3d if weight.dim() == 5 else F.conv_transpose2d
        y = fn(x, weight, bias, conv.stride, padding, conv.output_padding, conv.groups, conv.dilation)
    else:
        fn = F.conv3d if weight.dim() == 5 else F.conv2d
        y = fn(x, weight, bias, conv.stride, padding, conv.dilation, conv.groups)
    if not torch.is_grad_enabled() and x.is_contiguous(memory_format=layout) and not x.is_contiguous():
        y = y.contiguous(memory_format=layout)  # keep a channels-last pipeline channels-last
    y = torch.relu_(y) if relu else y
    return y


def _channels_last(x: torch.Tensor) -> torch.memory_format:
    return torch.channels_last_3d if x.dim() == 5 else torch.channels_last
