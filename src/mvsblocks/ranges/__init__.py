"""Depth ranges: the scene range, range samplers (full, fixed, variance, learned), their registry and REM."""

from mvsblocks.ranges.registry import SAMPLERS, make_sampler, register_sampler, sampler_names
from mvsblocks.ranges.rem import REM, RangeEstimationModule
from mvsblocks.ranges.sampler_base import DepthRangeSampler, PreviousStage, RangeSample, RelativeRange
from mvsblocks.ranges.samplers import FixedRange, FullRange, LearnedRange, VarianceRange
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
    "RelativeRange",
    "SceneRange",
    "VarianceRange",
    "make_sampler",
    "register_sampler",
    "sampler_names",
    "uniform_hypotheses",
]
