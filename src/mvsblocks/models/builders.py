"""The default blocks of :class:`mvsblocks.models.DDRNet` and how a config assembles them into stages.

A user swaps a block by passing its own factory to ``DDRNet`` instead of subclassing:

- ``feature_net``: a :class:`mvsblocks.interfaces.FeatureNet` (default :func:`default_feature_net`);
- ``regularizer_factory(in_channels, stage) → nn.Module``: ``(B, C, D, H, W) → (B, 1, D, H, W)``
  (default :func:`default_regularizer_factory`, a 3D U-Net per stage);
- ``rem_factory(num_hypotheses, stage) → nn.Module``: ``(B, D, H, W) → (B, H, W)`` uncertainty for the
  learned range (default :func:`default_rem_factory`).

Example:
    >>> from mvsblocks.models import DDRNetConfig
    >>> config = DDRNetConfig(num_hypotheses=(16, 8, 8))
    >>> stage = build_stage(config, 1, 16, default_regularizer_factory(config), default_rem_factory(config))
    >>> stage.sampler
    LearnedRange(num_hypotheses=8, interval_ratio=2.0, clamp=True, lam=None, scale=1.5)
"""

from __future__ import annotations

from typing import Callable, Optional

from torch import nn

from mvsblocks.cost.module import CostVolume
from mvsblocks.models.config import DDRNetConfig
from mvsblocks.models.stage import DepthStage
from mvsblocks.nn.fpn import FeaturePyramid
from mvsblocks.nn.unet3d import CostRegularizer3d
from mvsblocks.ranges.registry import make_sampler
from mvsblocks.ranges.rem import RangeEstimationModule
from mvsblocks.ranges.sampler_base import DepthRangeSampler
from mvsblocks.ranges.samplers import FullRange
from mvsblocks.regression.soft_argmin import SoftArgmin

__all__ = [
    "RegularizerFactory",
    "RemFactory",
    "build_stage",
    "default_feature_net",
    "default_regularizer_factory",
    "default_rem_factory",
    "stage_sampler",
]

#: ``(in_channels, stage) → regulariser`` mapping a cost volume to logits
RegularizerFactory = Callable[[int, int], nn.Module]
#: ``(num_hypotheses, stage) → REM`` mapping a probability volume to an uncertainty map
RemFactory = Callable[[int, int], nn.Module]


def default_feature_net(config: DDRNetConfig) -> FeaturePyramid:
    """The FPN of the paper: ``config.feature_channels`` base width, one level per stage."""
    return FeaturePyramid(config.feature_channels, num_stages=config.num_stages)


def default_regularizer_factory(config: DDRNetConfig) -> RegularizerFactory:
    """A 3D U-Net per stage with ``config.regularizer_channels[stage]`` base width."""

    def make(in_channels: int, stage: int) -> nn.Module:
        return CostRegularizer3d(in_channels, config.regularizer_channels[stage])

    return make


def default_rem_factory(config: DDRNetConfig) -> RemFactory:
    """The paper's REM with ``config.rem_channels`` base width (``config.rem_plain_last`` for its last layer)."""

    def make(num_hypotheses: int, stage: int) -> nn.Module:
        return RangeEstimationModule(num_hypotheses, config.rem_channels, config.rem_plain_last)

    return make


def stage_sampler(config: DDRNetConfig, stage: int) -> DepthRangeSampler:
    """The first stage's :class:`FullRange`, then the registered sampler ``config.sampler``."""
    D = config.num_hypotheses[stage]
    if stage == 0:
        return FullRange(D, inverse_depth=config.inverse_depth)
    ratio, clamp = config.interval_ratios[stage], config.clamp_stage(stage)
    return make_sampler(config.sampler, D, ratio, clamp=clamp, **config.sampler_kwargs())


def build_stage(
    config: DDRNetConfig,
    stage: int,
    feature_channels: int,
    regularizer_factory: RegularizerFactory,
    rem_factory: Optional[RemFactory],
) -> DepthStage:
    """Stage ``stage`` (0-based) of the model ``config`` describes, on ``feature_channels``-channel features.

    A REM follows every stage but the last when the sampler needs the uncertainty ``C``.
    """
    groups = config.groups[stage] if config.aggregation == "groupwise_correlation" else None
    cost = CostVolume(config.aggregation, groups, align_corners=config.align_corners)
    has_rem = config.uses_rem and stage < config.num_stages - 1 and rem_factory is not None
    rem = rem_factory(config.num_hypotheses[stage], stage) if has_rem else None
    return DepthStage(
        sampler=stage_sampler(config, stage),
        regularizer=regularizer_factory(cost.out_channels(feature_channels), stage),
        cost_volume=cost,
        soft_argmin=SoftArgmin("logits"),
        rem=rem,
    )
