"""The kernels, chosen once: :func:`set_kernels` converts a module tree to the fast kernels or back.

Two modes:

- ``"plain"``: PyTorch's modules as built, what the official code runs. This is the reference, and the
  state every block is constructed in.
- ``"fast"``: ``set_kernels(module, "fast")`` converts the tree once:

  - every ``nn.Conv2d``, ``nn.Conv3d``, ``nn.ConvTranspose2d`` and ``nn.ConvTranspose3d`` on the CPU in
    float32 becomes its oneDNN twin (:class:`OneDnnConv2d`, ...: a subclass with the same parameters,
    buffers, hooks and state-dict keys) whose forward calls oneDNN on channels-last tensors, with a
    hand-written backward (:class:`~mvsblocks.nn.onednn.OneDnnConvolution`), in training and inference;
  - the library's ``Conv → BatchNorm → activation`` blocks fold an eval-mode BatchNorm into that
    convolution (:meth:`mvsblocks.nn.ConvNormActNd.folded_parameters`);
  - the 3D U-Net computes its last decoder block a band of rows at a time in inference, and a
    :class:`mvsblocks.cost.CostVolume` streams its volume through the regulariser's first block
    (:mod:`mvsblocks.cost.fused`).

  ``set_kernels(module, "plain")`` gives back the plain classes with the same parameter objects, so an
  optimizer built before or after a conversion trains the same parameters and ``state_dict()`` never
  changes. Moving a converted convolution off the CPU or out of float32 (``.cuda()``, ``.double()``,
  ``.bfloat16()``) turns it back into the plain class: call ``set_kernels`` again after moving back.

Under ``torch.autocast`` and while ``torch.compile`` traces, a oneDNN convolution runs PyTorch's own
call (autocast and inductor pick their kernels). One correctness exception applies to every library
convolution in both modes: a CPU bfloat16 3D convolution (regular or transposed) whose weight needs a
gradient runs in float32 and rounds its output to bfloat16. PyTorch's oneDNN bfloat16 3D weight
gradient is wrong for some shapes (e.g. depth 2 with 32 channels in torch 2.13: values of order 1e35
where the true gradient is about 0.05), which a 3D U-Net meets at its coarsest level.

Example:
    >>> from mvsblocks.nn import CostRegularizer3d
    >>> net = CostRegularizer3d(8).eval()
    >>> x = torch.rand(1, 8, 8, 16, 16)
    >>> with torch.no_grad():
    ...     plain = net(x)
    ...     fast = set_kernels(net, "fast")(x)
    >>> bool((fast - plain).abs().max() < 1e-4), type(net.conv0.conv).__name__, kernels_of(net)
    (True, 'OneDnnConv3d', 'fast')
    >>> type(set_kernels(net, "plain").conv0.conv).__name__
    'Conv3d'
"""

from __future__ import annotations

from typing import Optional

import torch
import torch.nn.functional as F
from torch import nn

from mvsblocks.nn.onednn import OneDnnConvolution, is_transposed, onednn_convolution
from mvsblocks.validation import check_choice

__all__ = [
    "KERNEL_MODES",
    "OneDnnConv2d",
    "OneDnnConv3d",
    "OneDnnConvTranspose2d",
    "OneDnnConvTranspose3d",
    "apply_conv",
    "convolve",
    "explicit_padding",
    "kernels_of",
    "set_kernels",
]

#: the kernel modes (see the module docstring)
KERNEL_MODES = ("fast", "plain")


# ---------------------------------------------------------------------------------------------- kernels
def _default(conv: nn.Module, x, weight, bias, padding) -> torch.Tensor:
    """PyTorch's own convolution with ``conv``'s hyper-parameters (``padding`` overrides its padding)."""
    padding = tuple(conv.padding) if padding is None else tuple(padding)
    if is_transposed(conv):
        fn = F.conv_transpose3d if weight.dim() == 5 else F.conv_transpose2d
        return fn(x, weight, bias, conv.stride, padding, conv.output_padding, conv.groups, conv.dilation)
    fn = F.conv3d if weight.dim() == 5 else F.conv2d
    return fn(x, weight, bias, conv.stride, padding, conv.dilation, conv.groups)


def _bfloat16_3d_weight_grad(x: torch.Tensor, weight: torch.Tensor) -> bool:
    """A CPU 3D convolution that would run in bfloat16 and must give ``weight`` a gradient."""
    if weight.dim() != 5 or x.device.type != "cpu" or not (weight.requires_grad and torch.is_grad_enabled()):
        return False
    autocast_bf16 = torch.is_autocast_enabled("cpu") and torch.get_autocast_dtype("cpu") == torch.bfloat16
    return weight.dtype == torch.bfloat16 or autocast_bf16


def _plain_convolve(conv: nn.Module, x, weight, bias, padding) -> torch.Tensor:
    """PyTorch's convolution, with the bfloat16 weight-gradient fix (see the module docstring)."""
    if not _bfloat16_3d_weight_grad(x, weight):
        return _default(conv, x, weight, bias, padding)
    with torch.autocast("cpu", enabled=False):
        bias = None if bias is None else bias.float()
        y = _default(conv, x.float(), weight.float(), bias, padding)
    return y.to(torch.bfloat16)


class _OneDnnConvNd:
    """The oneDNN twin of a PyTorch convolution class (mixed in before it; see the module docstring)."""

    plain_class: type[nn.Module]

    def convolve(self, x, weight, bias, padding=None) -> torch.Tensor:
        """``self``'s operation on ``x`` with the given parameters, on oneDNN (channels-last output).

        ``padding`` overrides the padding (to stream depth windows); under autocast or while compiling it
        is PyTorch's own call.
        """
        if torch.is_autocast_enabled("cpu") or torch.compiler.is_compiling():
            return _plain_convolve(self, x, weight, bias, padding)
        if torch.is_grad_enabled():  # the same oneDNN call; without autograd, skip the Function's bookkeeping
            return OneDnnConvolution.apply(x, weight, bias, self, padding)
        return onednn_convolution(self, x, weight, bias, padding)

    def forward(self, x: torch.Tensor, output_size: Optional[list[int]] = None) -> torch.Tensor:
        if output_size is not None:  # a transposed convolution's explicit output size: PyTorch's call
            return self.plain_class.forward(self, x, output_size)
        return apply_conv(self, x)

    def _apply(self, fn, recurse: bool = True):
        module = super()._apply(fn, recurse)  # type: ignore[misc]
        if not _convertible(self):
            self.__class__ = self.plain_class  # moved off the CPU or out of float32: the plain kernel
        return module


class OneDnnConv2d(_OneDnnConvNd, nn.Conv2d):
    """``nn.Conv2d`` on oneDNN in channels-last (made by :func:`set_kernels`; same parameters and keys)."""

    plain_class = nn.Conv2d


class OneDnnConv3d(_OneDnnConvNd, nn.Conv3d):
    """``nn.Conv3d`` on oneDNN in channels-last (made by :func:`set_kernels`; same parameters and keys)."""

    plain_class = nn.Conv3d


class OneDnnConvTranspose2d(_OneDnnConvNd, nn.ConvTranspose2d):
    """``nn.ConvTranspose2d`` on oneDNN in channels-last (made by :func:`set_kernels`)."""

    plain_class = nn.ConvTranspose2d


class OneDnnConvTranspose3d(_OneDnnConvNd, nn.ConvTranspose3d):
    """``nn.ConvTranspose3d`` on oneDNN in channels-last (made by :func:`set_kernels`)."""

    plain_class = nn.ConvTranspose3d


_FAST = {cls.plain_class: cls for cls in (OneDnnConv2d, OneDnnConv3d, OneDnnConvTranspose2d, OneDnnConvTranspose3d)}


def _convertible(conv: nn.Module) -> bool:
    """A CPU float32 convolution with zero padding (``padding_mode`` others pad through :func:`explicit_padding`)."""
    weight = conv.weight
    return (
        weight.device.type == "cpu"
        and weight.dtype == torch.float32
        and weight.layout == torch.strided
        and torch.backends.mkldnn.is_available()
    )


def convolve(
    conv: nn.Module,
    x: torch.Tensor,
    weight: torch.Tensor,
    bias: Optional[torch.Tensor],
    padding: Optional[tuple[int, ...]] = None,
) -> torch.Tensor:
    """``conv``'s operation (regular or transposed, 2D or 3D) with the given parameters, on ``conv``'s kernel.

    The kernel is the one :func:`set_kernels` gave ``conv``: oneDNN for a converted convolution, else
    PyTorch's (with the bfloat16 fix of the module docstring).

    Args:
        conv: the ``nn.ConvNd`` / ``nn.ConvTransposeNd`` whose hyper-parameters apply.
        x: the input.
        weight, bias: the parameters to use (e.g. with a folded norm).
        padding: override the padding (used to stream depth windows).
    """
    if isinstance(conv, _OneDnnConvNd):
        return conv.convolve(x, weight, bias, padding)
    return _plain_convolve(conv, x, weight, bias, padding)


def explicit_padding(conv: nn.Module, x: torch.Tensor) -> tuple[torch.Tensor, Optional[tuple[int, ...]]]:
    """``(x, padding)`` for :func:`convolve`: a non-zero ``padding_mode`` applied to ``x`` by ``F.pad``.

    For ``padding_mode="zeros"`` it returns ``(x, None)`` (the convolution pads); for ``"reflect"``,
    ``"replicate"`` or ``"circular"`` it returns ``x`` padded as ``conv`` would pad it, and zero padding, so
    such convolutions also run on their kernel.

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
    """``conv(x)`` on ``conv``'s kernel (for bare ``nn.ConvNd`` layers inside the library's blocks).

    Example:
        >>> conv = nn.Conv2d(3, 4, 1)
        >>> apply_conv(conv, torch.rand(2, 3, 8, 8)).shape
        torch.Size([2, 4, 8, 8])
    """
    x, padding = explicit_padding(conv, x)
    return convolve(conv, x, conv.weight, conv.bias, padding)


# ---------------------------------------------------------------------------------------------- conversion
def set_kernels(module: nn.Module, mode: str) -> nn.Module:
    """Convert every convolution of ``module``'s tree to the ``mode`` kernels, once; returns ``module``.

    ``"fast"`` swaps each CPU float32 ``nn.Conv{2,3}d`` / ``nn.ConvTranspose{2,3}d`` (exactly those
    classes, not subclasses) for its oneDNN twin, and tells each module that has a ``kernels``
    attribute (the library's blocks: :class:`~mvsblocks.nn.ConvNormActNd`,
    :class:`~mvsblocks.nn.CostRegularizer3d`, :class:`~mvsblocks.cost.CostVolume`) its new mode;
    ``"plain"`` swaps them back. Parameters, buffers and hooks are the same objects before and after,
    so ``state_dict()`` and optimizers are unaffected.

    Raises:
        ValueError: an unknown mode.
        TypeError: ``module`` is not an ``nn.Module``.

    Example:
        >>> net = nn.Sequential(nn.Conv2d(3, 4, 3), nn.ReLU())
        >>> keys = list(net.state_dict())
        >>> type(set_kernels(net, "fast")[0]).__name__, list(net.state_dict()) == keys
        ('OneDnnConv2d', True)
    """
    check_choice(mode, "mode", KERNEL_MODES)
    if not isinstance(module, nn.Module):
        raise TypeError(f"`module` must be an nn.Module, got {type(module).__name__}")
    for child in module.modules():
        if mode == "fast" and type(child) in _FAST and _convertible(child):
            child.__class__ = _FAST[type(child)]
        elif mode == "plain" and isinstance(child, _OneDnnConvNd):
            child.__class__ = child.plain_class
        if isinstance(getattr(type(child), "kernels", None), str):  # a library block with its own fast form
            child.kernels = mode
    return module


def kernels_of(module: nn.Module) -> str:
    """``"fast"`` when some convolution of ``module`` runs on oneDNN, else ``"plain"``.

    Example:
        >>> kernels_of(nn.Conv2d(1, 1, 1)), kernels_of(set_kernels(nn.Conv2d(1, 1, 1), "fast"))
        ('plain', 'fast')
    """
    return "fast" if any(isinstance(m, _OneDnnConvNd) for m in module.modules()) else "plain"
