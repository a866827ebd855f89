"""Depth ranges: the scene range, range samplers (full, fixed, variance, learned) and REM."""

from mvsblocks.ranges.rem import REM, RangeEstimationModule
from mvsblocks.ranges.samplers import (
    SAMPLERS,
    DepthRangeSampler,
    FixedRange,
    FullRange,
    LearnedRange,
    PreviousStage,
    RangeSample,
    VarianceRange,
    make_sampler,
)
from mvsblocks.ranges.scene import SceneRange, uniform_hypotheses

__all__ = [
    "REM",
    "SAMPLERS",
    "DepthRangeSampler",
    "FixedRange",
    "FullRange",
    "LearnedRange",
    "PreviousStage",
    "RangeEstimationModule",
    "RangeSample",
    "SceneRange",
    "VarianceRange",
    "make_sampler",
    "uniform_hypotheses",
]
