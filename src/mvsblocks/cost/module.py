"""The :class:`CostVolume` module: the settings of :func:`mvsblocks.cost.cost_volume`, and its streamed form."""

from __future__ import annotations

from typing import Optional

import torch
from torch import nn

from mvsblocks.cost.fused import can_fuse_first_block, fused_cost_volume_block
from mvsblocks.cost.inputs import ProjectionLike, as_projection_matrices, check_groups
from mvsblocks.cost.volume import AGGREGATIONS, PER_CHANNEL_AGGREGATIONS, cost_volume, validate_cost_inputs
from mvsblocks.interfaces import DepthLocalBlock
from mvsblocks.validation import check_choice

__all__ = ["CostVolume"]


class CostVolume(nn.Module):
    """Module form of :func:`~mvsblocks.cost.cost_volume`; holds the aggregation settings.

    Args:
        aggregation: ``"variance"``, ``"groupwise_correlation"``, ``"visible_variance"`` (the
            variance over the views that see each sample, see
            :func:`~mvsblocks.cost.visible_variance_aggregation`) or ``"view_weighted_variance"`` (the
            same with each seeing view weighted by its match, see
            :func:`~mvsblocks.cost.view_weighted_variance_aggregation`).
        groups: number of groups ``G``, for group-wise correlation only (refused with the variances).
        depth_chunk: hypotheses per chunk in inference (``None``: automatic).
        align_corners: integer pixel centres (default).

    Shape:
        - features: ``(B, V, C, H, W)``; proj: ``(B, V, 4, 4)`` or :class:`~mvsblocks.geometry.Cameras` of the
          ``V`` views at the features' resolution; hypotheses: ``(B, D)`` or ``(B, D, H, W)``
        - output: ``(B, C, D, H, W)`` or ``(B, G, D, H, W)``

    Raises:
        ValueError: an unknown ``aggregation``, ``groups`` missing for group-wise correlation or given
            for a variance.

    Example:
        >>> cv = CostVolume("groupwise_correlation", groups=4)
        >>> P = torch.eye(4).repeat(2, 3, 1, 1)
        >>> P[..., :3, :3] = torch.tensor([[40.0, 0, 15.5], [0, 40, 11.5], [0, 0, 1]])
        >>> cv(torch.rand(2, 3, 8, 24, 32), P, torch.rand(2, 5) + 1).shape
        torch.Size([2, 4, 5, 24, 32])
    """

    def __init__(
        self,
        aggregation: str = "variance",
        groups: Optional[int] = None,
        depth_chunk: Optional[int] = None,
        align_corners: bool = True,
    ) -> None:
        super().__init__()
        check_choice(aggregation, "aggregation", AGGREGATIONS)
        check_groups(aggregation, groups)
        self.aggregation = aggregation
        self.groups = groups
        self.depth_chunk = depth_chunk
        self.align_corners = align_corners

    def out_channels(self, in_channels: int) -> int:
        """Channels of the cost volume built from ``in_channels``-channel features."""
        return in_channels if self.aggregation in PER_CHANNEL_AGGREGATIONS else int(self.groups)

    #: ``"plain"`` as built; converted to ``"fast"`` (:func:`mvsblocks.nn.set_kernels`), the volume is
    #: built in ``channels_last_3d`` by default and streamed through a regulariser's first block in inference
    #: (while ``torch.compile`` traces, whole contiguous volumes: inductor picks its own layouts)
    kernels: str = "plain"

    def forward(
        self,
        features: torch.Tensor,
        proj: ProjectionLike,
        hypotheses: torch.Tensor,
        memory_format: Optional[torch.memory_format] = None,
    ) -> torch.Tensor:
        """The volume, in ``memory_format`` (default: ``torch.channels_last_3d`` when converted to
        ``"fast"``, else contiguous, and while ``torch.compile`` traces; see :func:`cost_volume`)."""
        fast = self.kernels == "fast" and not torch.compiler.is_compiling()
        if memory_format is None:
            memory_format = torch.channels_last_3d if fast else torch.contiguous_format
        return cost_volume(
            features, proj, hypotheses, self.aggregation, self.groups, self.depth_chunk, self.align_corners,
            memory_format=memory_format, native=fast,
        )  # fmt: skip

    def can_stream_into(self, block: object) -> bool:
        """Whether this volume streams into ``block`` now: converted to ``"fast"``
        (:func:`mvsblocks.nn.set_kernels`), autograd off, not while ``torch.compile`` traces (a compiled
        model builds whole volumes), and a depth-local ``block``
        (:func:`~mvsblocks.cost.fused.can_fuse_first_block`). :meth:`stream_first_block` itself takes any
        depth-local block without autograd.

        Example:
            >>> from mvsblocks.nn import ConvNormAct3d, set_kernels
            >>> cv, block = CostVolume(), ConvNormAct3d(8, 8).eval()
            >>> with torch.no_grad():
            ...     plain = cv.can_stream_into(block)
            ...     fast = set_kernels(cv, "fast").can_stream_into(block)
            >>> plain, fast, cv.can_stream_into(block)  # the last with autograd on
            (False, True, False)
        """
        if self.kernels != "fast" or torch.is_grad_enabled() or torch.compiler.is_compiling():
            return False
        return can_fuse_first_block(block)

    def stream_first_block(
        self, features: torch.Tensor, proj: ProjectionLike, hypotheses: torch.Tensor, block: DepthLocalBlock
    ) -> torch.Tensor:
        """``block(self(features, proj, hypotheses))`` built a few planes at a time (autograd off).

        Args:
            features, proj, hypotheses: as for :meth:`forward`.
            block: a :class:`~mvsblocks.interfaces.DepthLocalBlock`, e.g. a regulariser's
                :meth:`~mvsblocks.interfaces.StreamableRegularizer.first_block`.

        Returns:
            ``(B, C_out, D, H, W)`` in ``channels_last_3d``, equal to the block of the whole volume.
        """
        proj = as_projection_matrices(proj)
        validate_cost_inputs(features, proj, hypotheses, self.aggregation, self.groups)
        return fused_cost_volume_block(
            features, proj, hypotheses, block, self.aggregation, self.groups, self.align_corners,
            native=self.kernels == "fast",
        )  # fmt: skip

    def extra_repr(self) -> str:
        extra = f", groups={self.groups}" if self.aggregation == "groupwise_correlation" else ""
        return f"aggregation={self.aggregation!r}{extra}"
