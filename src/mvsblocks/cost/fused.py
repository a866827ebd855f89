"""Inference: the cost volume fused with the first 3D block, never materialising the volume.

A :class:`mvsblocks.interfaces.DepthLocalBlock` (e.g. the 3D U-Net's first block, a 3×3×3 stride-1
convolution → eval-mode norm → activation) needs only three neighbouring depth planes of the cost
volume for each output plane. The volume is therefore built a few planes at a time and slid through
the block with a two-plane carry, so every plane is warped once and the largest live tensor is the
block's output (``C_out`` channels instead of the volume's ``C``). The output is in
``channels_last_3d``, the layout oneDNN convolves fastest on CPU.
"""

from __future__ import annotations

from typing import Optional

import torch

from mvsblocks.cost.volume import prepare_cost_volume
from mvsblocks.interfaces import DepthLocalBlock

__all__ = ["can_fuse_first_block", "fused_cost_volume_block"]


def can_fuse_first_block(block: object) -> bool:
    """Whether ``block`` declares :class:`~mvsblocks.interfaces.DepthLocalBlock` and is depth-local now.

    Example:
        >>> from mvsblocks.nn import ConvNormAct3d
        >>> can_fuse_first_block(ConvNormAct3d(4, 8).eval()), can_fuse_first_block(ConvNormAct3d(4, 8).train())
        (True, False)
    """
    return isinstance(block, DepthLocalBlock) and block.is_depth_local()


def fused_cost_volume_block(
    features: torch.Tensor,
    proj: torch.Tensor,
    hypotheses: torch.Tensor,
    block: DepthLocalBlock,
    aggregation: str = "variance",
    groups: Optional[int] = None,
    align_corners: bool = True,
    planes_per_chunk: int = 1,
    native: bool = False,
) -> torch.Tensor:
    """``block(cost_volume(features, proj, hypotheses))`` without the full volume (no autograd, no checks).

    Args:
        features: ``(B, V, C, H, W)``; view 0 is the reference.
        proj: ``(B, V, 4, 4)`` at the features' resolution.
        hypotheses: ``(B, D)`` or ``(B, D, H, W)``.
        block: a depth-local block (see :func:`can_fuse_first_block`).
        aggregation, groups, align_corners: as for :func:`mvsblocks.cost.cost_volume`.
        planes_per_chunk: new cost planes built per step (1, the default, keeps the window and the
            warp's temporaries smallest: 4 planes and 1).
        native: build the planes with the one-pass kernel where it applies (see :func:`mvsblocks.cost.cost_volume`).

    Returns:
        ``(B, C_out, D, H, W)`` in ``torch.channels_last_3d``.
    """
    if torch.is_grad_enabled() or not can_fuse_first_block(block):
        raise RuntimeError("fused_cost_volume_block needs autograd off and a depth-local first block")
    prepared = prepare_cost_volume(features, proj, aggregation, groups, align_corners, native)  # for every window
    B, _, _, H, W = features.shape
    D = hypotheses.shape[1]
    planes_per_chunk = max(1, int(planes_per_chunk))
    like = {"dtype": prepared.dtype, "device": features.device, "memory_format": torch.channels_last_3d}
    out = torch.empty(B, block.out_channels, D, H, W, **like)
    # a channels-last window of `planes_per_chunk` new planes after two carried ones (or zero padding)
    window = torch.empty(B, prepared.out_channels, planes_per_chunk + 3, H, W, **like).zero_()
    written, low = 0, 1  # window plane 1 is the zero plane before the first hypothesis
    for start in range(0, D, planes_per_chunk):
        stop = min(start + planes_per_chunk, D)
        prepared.fill_(hypotheses[:, start:stop], window[:, :, 2 : 2 + stop - start])
        end = 2 + stop - start
        if stop == D:
            window[:, :, end].zero_()  # the zero plane after the last hypothesis
            end += 1
        if end - low >= 3:  # at least one output plane has both neighbours
            planes = block.forward_depth_window(window[:, :, low:end])
            out[:, :, written : written + planes.shape[2]] = planes
            written += planes.shape[2]
            del planes
        window[:, :, :2] = window[:, :, end - 2 : end].clone()
        low = 0
    if written != D:  # pragma: no cover - an internal invariant of the window arithmetic
        raise RuntimeError(f"streamed {written} of {D} planes")
    return out
