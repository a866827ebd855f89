"""Direct oneDNN convolutions on the CPU: the no-autograd call and its autograd twin.

These are the kernels :mod:`mvsblocks.nn.kernels` sends CPU float32 convolutions to when the ``"fast"``
policy is on. PyTorch itself routes a batch-1 3D convolution to its slow native kernel whenever
``N·C·D·H <= 20480`` (whatever ``W`` is), which covers most layers of a 3D U-Net, in training and in
inference (a 10× slowdown). The functions here call oneDNN directly instead
(``mkldnn::_convolution_pointwise`` and its transposed twin, the kernels ``torch.compile`` uses on the
CPU), on ``channels_last`` / ``channels_last_3d`` tensors, the layout oneDNN convolves in place of.

Convention:
    ``conv`` is the ``nn.ConvNd`` / ``nn.ConvTransposeNd`` whose hyper-parameters apply; ``weight`` and
    ``bias`` are passed separately (e.g. with a folded norm). Inputs are ``(B, C, H, W)`` or
    ``(B, C, D, H, W)``.
"""

from __future__ import annotations

from typing import Any, Optional

import torch
from torch import nn
from torch.autograd.function import once_differentiable

__all__ = ["OneDnnConvolution", "channels_last", "is_transposed", "onednn_convolution"]

# PyTorch's own CPU heuristic: batch-1 inputs with N·C·D·H (N·C·H·W in 2D) at most this go to its native
# kernel. The backward below pads such inputs with a zero sample so that PyTorch keeps them on oneDNN.
_NATIVE_KERNEL_LIMIT = 20480


def channels_last(x: torch.Tensor) -> torch.memory_format:
    """``channels_last_3d`` for 5-D tensors, ``channels_last`` for 4-D ones."""
    return torch.channels_last_3d if x.dim() == 5 else torch.channels_last


def is_transposed(conv: nn.Module) -> bool:
    """Whether ``conv`` is a transposed convolution."""
    return isinstance(conv, nn.modules.conv._ConvTransposeNd)


def _hyper(conv: nn.Module, padding: Optional[tuple[int, ...]]) -> dict[str, Any]:
    return {
        "stride": tuple(conv.stride),
        "padding": tuple(conv.padding) if padding is None else tuple(padding),
        "dilation": tuple(conv.dilation),
        "groups": conv.groups,
        "transposed": is_transposed(conv),
        "output_padding": tuple(conv.output_padding) if is_transposed(conv) else (0,) * (conv.weight.dim() - 2),
    }


def _call(x: torch.Tensor, weight: torch.Tensor, bias: Optional[torch.Tensor], hp: dict[str, Any], attr: str):
    x = x.contiguous(memory_format=channels_last(x))
    if hp["transposed"]:
        return torch.ops.mkldnn._convolution_transpose_pointwise(
            x, weight, bias, hp["padding"], hp["output_padding"], hp["stride"], hp["dilation"], hp["groups"],
            attr, [], None,
        )  # fmt: skip
    return torch.ops.mkldnn._convolution_pointwise(
        x, weight, bias, hp["padding"], hp["stride"], hp["dilation"], hp["groups"], attr, [], None
    )


def onednn_convolution(
    conv: nn.Module,
    x: torch.Tensor,
    weight: torch.Tensor,
    bias: Optional[torch.Tensor],
    padding: Optional[tuple[int, ...]] = None,
) -> torch.Tensor:
    """``conv``'s operation through oneDNN, without autograd.

    No activation is fused: oneDNN's fused ReLU maps NaN to 0, which would hide a NaN input (PyTorch's
    ReLU keeps it), so callers apply their activation afterwards.

    Args:
        conv: the ``nn.ConvNd`` / ``nn.ConvTransposeNd`` whose hyper-parameters apply.
        x: ``(B, C_in, [D,] H, W)`` float32 on the CPU (converted to channels-last once).
        weight, bias: the parameters to use.
        padding: override the padding (used to stream depth chunks).

    Returns:
        The output in channels-last layout.

    Example:
        >>> conv = nn.Conv3d(4, 8, 3, padding=1)
        >>> x = torch.rand(1, 4, 6, 8, 10)
        >>> with torch.no_grad():
        ...     torch.allclose(onednn_convolution(conv, x, conv.weight, conv.bias), conv(x), atol=1e-5)
        True
    """
    return _call(x, weight, bias, _hyper(conv, padding), "none")


class OneDnnConvolution(torch.autograd.Function):
    """A convolution with autograd whose forward and backward both run on oneDNN (CPU float32).

    ``OneDnnConvolution.apply(x, weight, bias, conv, padding=None)`` equals ``conv(x)`` with ``conv``'s
    hyper-parameters (``padding``, when given, replaces its padding) and the given parameters. Without
    autograd it is the direct call (:func:`onednn_convolution`) and keeps nothing. The forward calls
    oneDNN directly on a channels-last input; the backward calls ``aten.convolution_backward`` on
    channels-last tensors and, for the batch-1 inputs that PyTorch would send to its native kernel, on a
    batch padded with one zero sample (which adds nothing to the weight and bias gradients).
    Double backward is not supported.

    Example:
        >>> conv = nn.Conv3d(2, 4, 3, padding=1, bias=False)
        >>> x = torch.rand(1, 2, 4, 6, 8, requires_grad=True)
        >>> y = OneDnnConvolution.apply(x, conv.weight, None, conv)
        >>> y.sum().backward()
        >>> x.grad.shape, conv.weight.grad.shape
        (torch.Size([1, 2, 4, 6, 8]), torch.Size([4, 2, 3, 3, 3]))
    """

    @staticmethod
    def forward(ctx, x, weight, bias, conv, padding=None):
        hp = _hyper(conv, padding)
        x = x.contiguous(memory_format=channels_last(x))
        ctx.hp, ctx.has_bias = hp, bias is not None
        ctx.save_for_backward(x, weight)
        return _call(x, weight, bias, hp, "none")

    @staticmethod
    @once_differentiable
    def backward(ctx, grad):
        x, weight = ctx.saved_tensors
        hp = ctx.hp
        mask = [ctx.needs_input_grad[0], ctx.needs_input_grad[1], ctx.needs_input_grad[2] and ctx.has_bias]
        grad = grad.contiguous(memory_format=channels_last(grad))
        batch = x.shape[0]
        if batch == 1 and x.shape[0] * x.shape[1] * x.shape[2] * x.shape[3] <= _NATIVE_KERNEL_LIMIT:
            x = torch.cat([x, torch.zeros_like(x)])  # keeps PyTorch on oneDNN; a zero sample adds nothing
            grad = torch.cat([grad, torch.zeros_like(grad)])
        bias_sizes = [weight.shape[1] * hp["groups"] if hp["transposed"] else weight.shape[0]]
        grad_x, grad_w, grad_b = torch.ops.aten.convolution_backward(
            grad, x, weight, bias_sizes if ctx.has_bias else None,
            hp["stride"], hp["padding"], hp["dilation"], hp["transposed"], hp["output_padding"], hp["groups"], mask,
        )  # fmt: skip
        if grad_x is not None and grad_x.shape[0] != batch:
            grad_x = grad_x[:batch]
        return grad_x, grad_w, grad_b if ctx.has_bias else None, None, None
