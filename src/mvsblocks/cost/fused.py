"""Inference: the cost volume fused with the first 3D convolution, never materialising the volume.

The first block of the 3D U-Net (a 3×3×3, stride-1 convolution → norm → activation) only needs three
neighbouring depth planes of the cost volume for each output plane. The volume is therefore built a
few planes at a time and slid through the convolution with a two-plane carry, so every plane is
warped once and the largest live tensor is the block's output (``C_out`` channels instead of the
volume's ``C``). The output is in ``channels_last_3d``, the layout oneDNN convolves fastest on CPU.
"""

from __future__ import annotations

from typing import Optional

import torch
from torch import nn
from torch.nn.modules.batchnorm import _BatchNorm

from mvsblocks.cost.volume import _fill, _prepare

__all__ = ["can_fuse_first_block", "fused_cost_volume_block"]


def can_fuse_first_block(block: nn.Module) -> bool:
    """Whether ``block`` (a ``ConvNormAct3d``) can consume the volume plane by plane.

    It must be a 3×3×3, stride-1, dilation-1 convolution padded by 1 (a ``ConvNormAct3d``, whose forward
    takes a ``padding`` override), and its norm must not look across depth: an eval-mode BatchNorm or
    none (a training-mode or group norm would see only a chunk).
    """
    if not hasattr(block, "can_fold"):
        return False
    conv = getattr(block, "conv", None)
    norm = getattr(block, "bn", None)
    if not isinstance(conv, nn.Conv3d) or conv.groups != 1:
        return False
    shape_ok = conv.kernel_size[0] == 3 and conv.stride == (1, 1, 1) and conv.dilation == (1, 1, 1)
    norm_ok = isinstance(norm, nn.Identity) or (isinstance(norm, _BatchNorm) and not norm.training)
    return shape_ok and conv.padding[0] == 1 and norm_ok and conv.padding_mode == "zeros"


def fused_cost_volume_block(
    features: torch.Tensor,
    proj: torch.Tensor,
    hypotheses: torch.Tensor,
    block: nn.Module,
    aggregation: str = "variance",
    groups: Optional[int] = None,
    align_corners: bool = True,
    planes_per_chunk: int = 2,
) -> torch.Tensor:
    """``block(cost_volume(features, proj, hypotheses))`` without the full volume (no autograd).

    Args:
        features: ``(B, V, C, H, W)``; view 0 is the reference.
        proj: ``(B, V, 4, 4)`` at the features' resolution.
        hypotheses: ``(B, D)`` or ``(B, D, H, W)``.
        block: the regulariser's first block (see :func:`can_fuse_first_block`).
        aggregation, groups, align_corners: as for :func:`mvsblocks.cost.cost_volume`.
        planes_per_chunk: new cost planes built per step.

    Returns:
        ``(B, C_out, D, H, W)`` in ``torch.channels_last_3d``.
    """
    if torch.is_grad_enabled() or not can_fuse_first_block(block):
        raise RuntimeError("fused_cost_volume_block needs autograd off and a fusable first block")
    B, _, _, H, W = features.shape
    D = hypotheses.shape[1]
    planes_per_chunk = max(2, int(planes_per_chunk))  # a first window needs 3 planes: padding + 2
    cost_channels = features.shape[2] if aggregation == "variance" else int(groups)
    out = torch.empty(
        B,
        block.out_channels,
        D,
        H,
        W,
        dtype=torch.promote_types(features.dtype, torch.float32),
        device=features.device,
        memory_format=torch.channels_last_3d,
    )
    # a channels-last window of `planes_per_chunk` new planes after two carried ones (or zero padding)
    window = torch.empty(
        B,
        cost_channels,
        planes_per_chunk + 3,
        H,
        W,
        dtype=torch.promote_types(features.dtype, torch.float32),
        device=features.device,
        memory_format=torch.channels_last_3d,
    ).zero_()
    padding = (0, *block.conv.padding[1:])  # depth padding is in the window
    prep = _prepare(features, proj, aggregation, groups, align_corners)  # shared by every window
    written, first = 0, 1  # the first window starts with a single zero plane
    for start in range(0, D, planes_per_chunk):
        stop = min(start + planes_per_chunk, D)
        n = stop - start
        _fill(prep, hypotheses[:, start:stop], window[:, :, 2 : 2 + n], None)
        end = 2 + n
        if stop == D:
            window[:, :, end].zero_()  # the zero plane after the last hypothesis
            end += 1
        planes = block(window[:, :, 2 - first : end], padding=padding)
        out[:, :, written : written + planes.shape[2]] = planes
        written += planes.shape[2]
        window[:, :, :2] = window[:, :, end - 2 : end].clone()
        first = 2
        del planes
    assert written == D
    return out
