"""The kernel policy: the one place that picks the backend and memory format of every convolution.

Two modes:

- ``"fast"`` (default): on the CPU, float32 convolutions (2D and 3D, regular and transposed) run on
  oneDNN in channels-last layout, in training (:class:`~mvsblocks.nn.onednn.OneDnnConvolution`, with
  autograd) and in inference (:func:`~mvsblocks.nn.onednn.onednn_convolution`, with an eval-mode
  BatchNorm folded into the weights); inference streams cost volumes through the first
  3D block. Any size.
- ``"plain"``: PyTorch's default choices everywhere, which is what the official code runs.

Whatever the mode, the policy leaves PyTorch's choice alone on CUDA (cuDNN), for non-float32 dtypes,
under ``torch.autocast`` and inside ``torch.compile`` (inductor picks its own kernels), with one
correctness exception in both modes: a CPU bfloat16 3D convolution (regular or transposed) whose weight
needs a gradient runs in float32 and rounds its output to bfloat16 (backend ``"float32_upcast"``).
PyTorch's oneDNN bfloat16 3D weight gradient is wrong for some shapes (e.g. depth 2 with 32 channels
in torch 2.13: values of order 1e35 where the true gradient is about 0.05), which a 3D U-Net meets at
its coarsest level.

The mode is a context variable: :func:`use_kernels` sets it for a block of code, and
:meth:`mvsblocks.models.DDRNet.set_kernels` pins it for one model.

Example:
    >>> from mvsblocks.nn import CostRegularizer3d
    >>> net = CostRegularizer3d(8).eval()
    >>> x = torch.rand(1, 8, 8, 16, 16)
    >>> with torch.no_grad():
    ...     fast = net(x)
    ...     with use_kernels("plain"):
    ...         plain = net(x)
    >>> bool((fast - plain).abs().max() < 1e-4), kernel_mode()
    (True, 'fast')
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Optional

import torch
import torch.nn.functional as F
from torch import nn

from mvsblocks._checks import check_choice
from mvsblocks.nn.onednn import OneDnnConvolution, channels_last, is_transposed, onednn_convolution

__all__ = [
    "KERNEL_MODES",
    "apply_conv",
    "conv_backend",
    "conv_forward",
    "explicit_padding",
    "kernel_mode",
    "preferred_memory_format",
    "streams_cost_volumes",
    "use_kernels",
]

#: the kernel modes (see the module docstring)
KERNEL_MODES = ("fast", "plain")

_MODE: ContextVar[str] = ContextVar("mvsblocks_kernels", default="fast")


def kernel_mode() -> str:
    """The kernel mode in effect here: ``"fast"`` (default) or ``"plain"``."""
    return _MODE.get()


@contextmanager
def use_kernels(mode: str) -> Iterator[None]:
    """Run the enclosed code with kernel mode ``mode`` (``"fast"`` or ``"plain"``).

    Raises:
        ValueError: an unknown mode.
    """
    check_choice(mode, "kernels", KERNEL_MODES)
    token = _MODE.set(mode)
    try:
        yield
    finally:
        _MODE.reset(token)


def _fast_cpu(x: torch.Tensor) -> bool:
    """Fast mode, and ``x`` is a CPU float32 tensor that oneDNN can take outside autocast/compile."""
    if torch.compiler.is_compiling() or _MODE.get() != "fast":
        return False
    return (
        x.device.type == "cpu"
        and x.dtype == torch.float32
        and x.layout == torch.strided
        and torch.backends.mkldnn.is_available()
        and torch.backends.mkldnn.enabled
        and not torch.is_autocast_enabled("cpu")
    )


def conv_backend(x: torch.Tensor, weight: torch.Tensor) -> str:
    """The backend of a convolution of ``x`` with ``weight`` here and now.

    Returns:
        ``"onednn"`` (no autograd: direct oneDNN call), ``"onednn_autograd"``
        (:class:`~mvsblocks.nn.onednn.OneDnnConvolution`), ``"float32_upcast"`` (a CPU bfloat16 3D
        convolution whose weight needs a gradient; see the module docstring) or ``"default"``
        (PyTorch's choice).
    """
    if _bfloat16_3d_weight_grad(x, weight):
        return "float32_upcast"
    if not (_fast_cpu(x) and weight.dtype == torch.float32):
        return "default"
    return "onednn_autograd" if torch.is_grad_enabled() else "onednn"


def _bfloat16_3d_weight_grad(x: torch.Tensor, weight: torch.Tensor) -> bool:
    """A CPU 3D convolution that would run in bfloat16 and must give ``weight`` a gradient."""
    if weight.dim() != 5 or x.device.type != "cpu" or torch.compiler.is_compiling():
        return False
    if not (torch.is_grad_enabled() and weight.requires_grad):
        return False
    autocast_bf16 = torch.is_autocast_enabled("cpu") and torch.get_autocast_dtype("cpu") == torch.bfloat16
    return weight.dtype == torch.bfloat16 or autocast_bf16


def _float32_upcast(conv: nn.Module, x, weight, bias, padding) -> torch.Tensor:
    """The convolution in float32 (autocast off), rounded to bfloat16: exact gradients for every shape."""
    with torch.autocast("cpu", enabled=False):
        bias = None if bias is None else bias.float()
        y = _default(conv, x.float(), weight.float(), bias, padding)
    return y.to(torch.bfloat16)


def preferred_memory_format(x: torch.Tensor) -> torch.memory_format:
    """The layout to build a convolution input like ``x`` in: channels-last on the fast CPU path, else contiguous.

    Example:
        >>> preferred_memory_format(torch.rand(1, 2, 3, 4, 5))
        torch.channels_last_3d
    """
    return channels_last(x) if _fast_cpu(x) else torch.contiguous_format


def streams_cost_volumes() -> bool:
    """Whether inference may stream cost volumes through a regulariser's first block (fast mode, no autograd).

    Streaming is a memory layout choice, not a kernel choice, so it applies on every device.
    """
    if torch.compiler.is_compiling():  # compiled graphs fuse the plain path themselves
        return False
    return _MODE.get() == "fast" and not torch.is_grad_enabled()


def _default(conv: nn.Module, x, weight, bias, padding) -> torch.Tensor:
    padding = tuple(conv.padding) if padding is None else tuple(padding)
    if is_transposed(conv):
        fn = F.conv_transpose3d if weight.dim() == 5 else F.conv_transpose2d
        return fn(x, weight, bias, conv.stride, padding, conv.output_padding, conv.groups, conv.dilation)
    fn = F.conv3d if weight.dim() == 5 else F.conv2d
    return fn(x, weight, bias, conv.stride, padding, conv.dilation, conv.groups)


def conv_forward(
    conv: nn.Module,
    x: torch.Tensor,
    weight: torch.Tensor,
    bias: Optional[torch.Tensor],
    relu: bool = False,
    padding: Optional[tuple[int, ...]] = None,
) -> torch.Tensor:
    """``conv``'s operation (regular or transposed, 2D or 3D) with the given parameters, on the policy's backend.

    Args:
        conv: the ``nn.ConvNd`` / ``nn.ConvTransposeNd`` whose hyper-parameters apply.
        x: the input.
        weight, bias: the parameters to use (e.g. with a folded norm).
        relu: apply ReLU afterwards (in place without autograd; NaN stays NaN, as in PyTorch).
        padding: override the padding (used to stream depth chunks; with autograd it takes PyTorch's
            kernels).
    """
    backend = conv_backend(x, weight)
    if backend == "onednn":
        y = onednn_convolution(conv, x, weight, bias, padding)
    elif backend == "onednn_autograd" and padding is None:
        y = OneDnnConvolution.apply(x, weight, bias, conv)
    elif backend == "float32_upcast":
        y = _float32_upcast(conv, x, weight, bias, padding)
    else:
        y = _default(conv, x, weight, bias, padding)
    if relu:
        y = torch.relu(y) if torch.is_grad_enabled() else torch.relu_(y)
    return y


def explicit_padding(conv: nn.Module, x: torch.Tensor) -> tuple[torch.Tensor, Optional[tuple[int, ...]]]:
    """``(x, padding)`` for :func:`conv_forward`: a non-zero ``padding_mode`` applied to ``x`` by ``F.pad``.

    For ``padding_mode="zeros"`` it returns ``(x, None)`` (the convolution pads); for ``"reflect"``,
    ``"replicate"`` or ``"circular"`` it returns ``x`` padded as ``conv`` would pad it, and zero padding, so
    such convolutions also run on the policy's backend.

    Example:
        >>> conv = nn.Conv2d(1, 1, 3, padding=1, padding_mode="replicate")
        >>> x, padding = explicit_padding(conv, torch.rand(1, 1, 4, 5))
        >>> tuple(x.shape), padding
        ((1, 1, 6, 7), (0, 0))
    """
    if conv.padding_mode == "zeros":
        return x, None
    spatial = len(conv.kernel_size)
    if conv.padding == "valid":
        return x, (0,) * spatial
    if conv.padding == "same":
        totals = [d * (k - 1) for d, k in zip(conv.dilation, conv.kernel_size)]
        pairs = [(total // 2, total - total // 2) for total in totals]
    else:
        pairs = [(p, p) for p in conv.padding]
    pad = [side for pair in reversed(pairs) for side in pair]  # F.pad: last dimension first
    return F.pad(x, pad, mode=conv.padding_mode), (0,) * spatial


def apply_conv(conv: nn.Module, x: torch.Tensor) -> torch.Tensor:
    """``conv(x)`` on the policy's backend (for bare ``nn.ConvNd`` layers inside the library's blocks).

    Example:
        >>> conv = nn.Conv2d(3, 4, 1)
        >>> apply_conv(conv, torch.rand(2, 3, 8, 8)).shape
        torch.Size([2, 4, 8, 8])
    """
    x, padding = explicit_padding(conv, x)
    return conv_forward(conv, x, conv.weight, conv.bias, padding=padding)
