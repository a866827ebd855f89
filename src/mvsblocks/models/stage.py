"""One coarse-to-fine stage: sample → warp → aggregate → regularise → softmax → soft-argmin → REM.

The same class serves every stage; what differs between stages (hypothesis count, interval ratio,
sampler, clamping, whether a REM follows) is configuration, not control flow.
"""

from __future__ import annotations

from typing import NamedTuple, Optional

import torch
import torch.nn.functional as F
from torch import nn

from mvsblocks.cost.fused import can_fuse_first_block, fused_cost_volume_block
from mvsblocks.cost.volume import CostVolume, _cost_volume_unchecked
from mvsblocks.models.outputs import StageOutput
from mvsblocks.nn.onednn import MIN_ELEMENTS
from mvsblocks.ranges.samplers import DepthRangeSampler, PreviousStage
from mvsblocks.ranges.scene import SceneRange
from mvsblocks.regression import _expected, photometric_confidence

__all__ = ["DepthStage", "StageResult"]


class StageResult(NamedTuple):
    """What :class:`DepthStage` returns.

    Attributes:
        output: this stage's :class:`StageOutput` (``lo``/``hi``/``refined_depth`` still unset).
        prev_bounds: the range ``(lo, hi)`` this stage sampled from, expressed at the previous stage's
            resolution (for the previous stage's clamp-refined depth), or ``None`` at the first stage.
    """

    output: StageOutput
    prev_bounds: Optional[tuple[torch.Tensor, torch.Tensor]]


class DepthStage(nn.Module):
    """A depth-estimation stage.

    Args:
        num_hypotheses: ``D_k``.
        interval_ratio: ``r_k``.
        sampler: the range sampler (:class:`mvsblocks.ranges.FullRange` for the first stage).
        regularizer: maps the cost volume ``(B, C', D, H, W)`` to logits ``(B, 1, D, H, W)``.
        cost_volume: the :class:`mvsblocks.cost.CostVolume` settings.
        rem: a REM applied to this stage's probability volume, or ``None``.
        clamp: clamp this stage's range to the scene bounds.

    Attributes:
        lean_inference: without autograd, stream large cost volumes through the regulariser's first
            block instead of materialising them (default True; see :mod:`mvsblocks.cost.fused`).

    Shape:
        - features: ``(B, V, C, H, W)``; proj: ``(B, V, 4, 4)`` at this stage's resolution
        - output: :class:`StageResult`
    """

    def __init__(
        self,
        num_hypotheses: int,
        interval_ratio: float,
        sampler: DepthRangeSampler,
        regularizer: nn.Module,
        cost_volume: CostVolume,
        rem: Optional[nn.Module] = None,
        clamp: bool = True,
    ) -> None:
        super().__init__()
        self.num_hypotheses = num_hypotheses
        self.interval_ratio = float(interval_ratio)
        self.clamp = clamp
        self.sampler = sampler
        self.cost_volume = cost_volume
        self.regularizer = regularizer
        self.rem = rem
        self.lean_inference = True

    def forward(
        self,
        features: torch.Tensor,
        proj: torch.Tensor,
        scene: SceneRange,
        prev: Optional[PreviousStage] = None,
    ) -> StageResult:
        size = (features.shape[-2], features.shape[-1])
        sample = self.sampler(prev, self.num_hypotheses, self.interval_ratio, size, scene, self.clamp)
        prev_bounds = None
        if prev is not None:
            prev_bounds = self.sampler.bounds(prev, self.num_hypotheses, self.interval_ratio, scene, self.clamp)
        # The warp never differentiates through the hypotheses; the regression does (as in the official
        # code), which is how the next stages' depth losses reach the previous stage's REM.
        hypotheses = sample.hypotheses
        logits = self._regularised_cost(features, proj, hypotheses.detach()).squeeze(1)
        probability = F.softmax(logits.float(), dim=1)
        depth = _expected(probability, hypotheses)
        confidence = photometric_confidence(probability)
        uncertainty = self.rem(probability.detach()) if self.rem is not None else None
        output = StageOutput(depth, confidence, probability, hypotheses.detach(), uncertainty)
        return StageResult(output, prev_bounds)

    def _lean(self, volume_elements: int) -> bool:
        """Stream the cost volume through the first 3D block: inference on large volumes only.

        Small volumes (below :data:`mvsblocks.nn.onednn.MIN_ELEMENTS`) take the plain path, whose
        numbers match the official code's to float rounding.
        """
        first = getattr(self.regularizer, "conv0", None)
        return (
            self.lean_inference
            and not torch.is_grad_enabled()
            and not torch.compiler.is_compiling()  # compiled graphs fuse the plain path themselves
            and volume_elements >= MIN_ELEMENTS
            and hasattr(self.regularizer, "decode")
            and first is not None
            and can_fuse_first_block(first)
        )

    def _regularised_cost(self, features: torch.Tensor, proj: torch.Tensor, hypotheses: torch.Tensor) -> torch.Tensor:
        """Logits ``(B, 1, D, H, W)``; in inference the cost volume streams through the first 3D block."""
        cv = self.cost_volume
        B, _, C, H, W = features.shape
        if self._lean(B * cv.out_channels(C) * hypotheses.shape[1] * H * W):
            first = fused_cost_volume_block(
                features, proj, hypotheses, self.regularizer.conv0, cv.aggregation, cv.groups, cv.align_corners
            )
            return self.regularizer.decode(first)
        volume = _cost_volume_unchecked(
            features, proj, hypotheses, cv.aggregation, cv.groups, cv.depth_chunk, cv.align_corners
        )
        return self.regularizer(volume)

    def extra_repr(self) -> str:
        return f"num_hypotheses={self.num_hypotheses}, interval_ratio={self.interval_ratio}, clamp={self.clamp}"
