"""Depth ranges: the scene range, range samplers (full, fixed, variance, learned), their registry and REM.

A custom sampler subclasses :class:`DepthRangeSampler` (or :class:`RelativeRange` for ``[d - below,
d + above]`` ranges) and uses the helpers :func:`upsample_map`, :func:`stage_interval`,
:func:`uniform_hypotheses` and :func:`check_previous_stage`; :func:`register_sampler` makes it a
``DDRNetConfig(sampler=...)`` choice.
"""

from mvsblocks.ranges.registry import SAMPLERS, make_sampler, register_sampler, sampler_names, unregister_sampler
from mvsblocks.ranges.rem import REM, RangeEstimationModule
from mvsblocks.ranges.sampler_base import (
    DepthRangeSampler,
    PreviousStage,
    RangeSample,
    RelativeRange,
    check_previous_stage,
    stage_interval,
    upsample_map,
)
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
    "check_previous_stage",
    "make_sampler",
    "register_sampler",
    "sampler_names",
    "stage_interval",
    "uniform_hypotheses",
    "unregister_sampler",
    "upsample_map",
]
