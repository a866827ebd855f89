"""One coarse-to-fine stage: sample → warp + aggregate → regularise → soft-argmin → REM.

The same class serves every stage; what differs between stages (hypothesis count, interval ratio,
clamping, sampler, whether a REM follows) lives in the blocks it is given, not in control flow. The
stage composes public blocks through their declared interfaces:

- a :class:`mvsblocks.ranges.DepthRangeSampler` (``sampler(prev, scene, size)``, ``sampler.bounds``);
- a :class:`mvsblocks.cost.CostVolume`;
- a regulariser ``(B, C, D, H, W) → (B, 1, D, H, W)`` logits; when it declares
  :class:`mvsblocks.interfaces.StreamableRegularizer`, inference may stream the cost volume through its
  first block instead of materialising the volume;
- a :class:`mvsblocks.regression.SoftArgmin`;
- optionally a REM ``(B, D, H, W) → (B, H, W)``.
"""

from __future__ import annotations

from typing import Optional

import torch
from torch import nn

from mvsblocks.cost.module import CostVolume
from mvsblocks.interfaces import StreamableRegularizer
from mvsblocks.models.outputs import StageOutput
from mvsblocks.nn.dtypes import cast_to_module, parameter_dtype
from mvsblocks.ranges.sampler_base import DepthRangeSampler, PreviousStage
from mvsblocks.ranges.scene import SceneRange
from mvsblocks.regression.soft_argmin import SoftArgmin

__all__ = ["DepthStage"]


class DepthStage(nn.Module):
    """A depth-estimation stage.

    Args:
        sampler: the range sampler, holding ``D_k``, ``r_k`` and the clamp
            (:class:`mvsblocks.ranges.FullRange` for the first stage).
        regularizer: maps the cost volume ``(B, C', D, H, W)`` to logits ``(B, 1, D, H, W)``.
        cost_volume: the :class:`mvsblocks.cost.CostVolume` (default: variance).
        soft_argmin: the :class:`mvsblocks.regression.SoftArgmin` applied to the logits (default: logits).
        rem: a REM applied to this stage's probability volume, or ``None``.

    Converted to the ``"fast"`` kernels (:func:`mvsblocks.nn.set_kernels`), the cost volume is built in
    ``channels_last_3d`` and, without autograd, streamed through a
    :class:`~mvsblocks.interfaces.StreamableRegularizer`'s first block instead of being materialised
    (:meth:`mvsblocks.cost.CostVolume.can_stream_into` decides); ``"plain"`` builds it whole.

    Shape:
        - features: ``(B, V, C, H, W)``; proj: ``(B, V, 4, 4)`` at this stage's resolution
        - output: :class:`StageOutput`, this stage's own outputs; ``range_lo``/``range_hi`` hold the range
          it sampled at the previous stage's resolution (``None`` at the first stage)

    Example:
        >>> from mvsblocks.nn import CostRegularizer3d
        >>> from mvsblocks.ranges import FullRange
        >>> stage = DepthStage(FullRange(8), CostRegularizer3d(4))
        >>> P = torch.eye(4).repeat(1, 2, 1, 1); P[0, 1, 0, 3] = -1.0
        >>> P[..., :3, :3] = torch.tensor([[20.0, 0, 7.5], [0, 20, 7.5], [0, 0, 1]])
        >>> scene = SceneRange.from_depth_values(torch.linspace(2.0, 9.0, 32)[None])
        >>> stage(torch.rand(1, 2, 4, 16, 16), P, scene).depth.shape
        torch.Size([1, 16, 16])
    """

    def __init__(
        self,
        sampler: DepthRangeSampler,
        regularizer: nn.Module,
        cost_volume: Optional[CostVolume] = None,
        soft_argmin: Optional[SoftArgmin] = None,
        rem: Optional[nn.Module] = None,
    ) -> None:
        super().__init__()
        self.sampler = sampler
        self.cost_volume = cost_volume if cost_volume is not None else CostVolume()
        self.regularizer = regularizer
        self.soft_argmin = soft_argmin if soft_argmin is not None else SoftArgmin("logits")
        self.rem = rem

    @property
    def num_hypotheses(self) -> int:
        """``D_k`` (held by the sampler)."""
        return self.sampler.num_hypotheses

    def forward(
        self,
        features: torch.Tensor,
        proj: torch.Tensor,
        scene: SceneRange,
        prev: Optional[PreviousStage] = None,
    ) -> StageOutput:
        size = (features.shape[-2], features.shape[-1])
        sample = self.sampler(prev, scene, size)
        # the same range at the previous stage's resolution: what that stage's clamp-refined depth reads
        range_lo, range_hi = self.sampler.bounds(prev, scene) if prev is not None else (None, None)
        # The warp never differentiates through the hypotheses; the regression does (as in the official
        # code), which is how the next stages' depth losses reach the previous stage's REM.
        hypotheses = sample.hypotheses
        logits = self._regularised_cost(features, proj, hypotheses.detach()).squeeze(1)
        regressed = self.soft_argmin(logits, hypotheses)
        probability = regressed.probability
        uncertainty = self.rem(cast_to_module(probability.detach(), self.rem)) if self.rem is not None else None
        return StageOutput(
            regressed.depth, regressed.confidence, probability, hypotheses.detach(), uncertainty, range_lo, range_hi
        )

    def _streams(self, features: torch.Tensor) -> bool:
        """Stream the cost volume through the regulariser's first block (the cost volume's kernels decide when)."""
        if not isinstance(self.regularizer, StreamableRegularizer):
            return False
        # the streamed volume is built in the cost volume's dtype (>= float32): the block must share it
        same_dtype = parameter_dtype(self.regularizer) == torch.promote_types(features.dtype, torch.float32)
        return same_dtype and self.cost_volume.can_stream_into(self.regularizer.first_block())

    def _regularised_cost(self, features: torch.Tensor, proj: torch.Tensor, hypotheses: torch.Tensor) -> torch.Tensor:
        """Logits ``(B, 1, D, H, W)``; in inference the cost volume may stream through the first block."""
        if self._streams(features):
            regularizer: StreamableRegularizer = self.regularizer  # type: ignore[assignment]
            first = self.cost_volume.stream_first_block(features, proj, hypotheses, regularizer.first_block())
            return regularizer.decode(first)
        # built in the layout of the cost volume's kernels (channels-last when fast); half-precision
        # features give a float32 volume; a half-precision regulariser takes it in its dtype
        volume = self.cost_volume(features, proj, hypotheses)
        return self.regularizer(cast_to_module(volume, self.regularizer))
