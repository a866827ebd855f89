"""The declared interfaces between the blocks (``typing.Protocol``), so that injected blocks have a stated contract.

- :class:`FeatureNet`: what :class:`mvsblocks.models.DDRNet` needs of a feature network.
- :class:`DepthLocalBlock`: a 3D block whose output plane ``d`` reads only input planes ``d-1 .. d+1``,
  so a cost volume can be streamed through it a few planes at a time
  (:meth:`mvsblocks.cost.CostVolume.stream_first_block`).
- :class:`StreamableRegularizer`: a cost regulariser that opens with a :class:`DepthLocalBlock` and can
  decode that block's output, so :class:`mvsblocks.models.DepthStage` may stream the cost volume into
  it in inference.

Blocks declare an interface by inheriting from it (``class CostRegularizer3d(nn.Module,
StreamableRegularizer)``); any object with the same members satisfies it too.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import torch

__all__ = ["DepthLocalBlock", "FeatureNet", "StreamableRegularizer"]


@runtime_checkable
class FeatureNet(Protocol):
    """A feature network: ``(B, 3, H, W)`` images → one feature map per stage, coarse first.

    Attributes:
        out_channels: channels per level, coarse to fine (``[32, 16, 8]`` for the default FPN).
    """

    out_channels: Sequence[int]

    def __call__(self, images: torch.Tensor) -> Sequence[torch.Tensor]: ...


@runtime_checkable
class DepthLocalBlock(Protocol):
    """A 3D block ``(B, C, D, H, W) → (B, C_out, D, H, W)`` that may consume a volume a few planes at a time.

    Attributes:
        out_channels: ``C_out``.
    """

    out_channels: int

    def is_depth_local(self) -> bool:
        """Whether the block, in its current mode, reads only planes ``d-1 .. d+1`` for output plane ``d``
        (a 3-deep, stride-1 convolution padded by 1 in depth, and no norm that looks across depth)."""
        ...

    def forward_depth_window(self, window: torch.Tensor) -> torch.Tensor:
        """The block without depth padding: ``(B, C, n + 2, H, W) → (B, C_out, n, H, W)``."""
        ...


@runtime_checkable
class StreamableRegularizer(Protocol):
    """A cost regulariser ``(B, C, D, H, W) → (B, 1, D, H, W)`` that is ``decode(first_block()(volume))``."""

    def first_block(self) -> DepthLocalBlock:
        """The opening block, to stream the cost volume through."""
        ...

    def decode(self, first: torch.Tensor) -> torch.Tensor:
        """Everything after the first block: ``(B, C_first, D, H, W) → (B, 1, D, H, W)`` logits."""
        ...
