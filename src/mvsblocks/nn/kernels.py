"""The inference-kernel switch of the library's blocks (see :mod:`mvsblocks.nn.onednn`)."""

from __future__ import annotations

from torch import nn

from mvsblocks.nn.layers import ConvNormActNd
from mvsblocks.nn.unet3d import CostRegularizer3d

__all__ = ["set_fast_inference"]


def set_fast_inference(root: nn.Module, enabled: bool) -> None:
    """Let the blocks under ``root`` send large inference inputs to oneDNN (``True``) or keep PyTorch's kernels.

    Sets ``fast_inference`` on every :class:`mvsblocks.nn.ConvNormActNd` block and every
    :class:`mvsblocks.nn.CostRegularizer3d` (its last convolution) under ``root``.

    Example:
        >>> net = CostRegularizer3d(8)
        >>> set_fast_inference(net, False)
        >>> net.fast_inference, net.conv0.fast_inference
        (False, False)
    """
    for module in root.modules():
        if isinstance(module, (ConvNormActNd, CostRegularizer3d)):
            module.fast_inference = bool(enabled)
