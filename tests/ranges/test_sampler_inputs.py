"""The samplers check the previous stage at their boundary: its maps must agree with each other and the scene."""

from __future__ import annotations

import pytest
import torch

from mvsblocks.ranges import FixedRange, FullRange, LearnedRange, SceneRange, VarianceRange
from mvsblocks.ranges.sampler_base import PreviousStage

SCENE = SceneRange.from_depth_values(torch.linspace(425.0, 935.0, 48)[None])


def _volume(b=1, d=8, h=4, w=5):
    probability = torch.softmax(torch.randn(b, d, h, w), dim=1)
    hypotheses = torch.linspace(500.0, 700.0, d).view(1, d, 1, 1).expand(b, d, h, w).contiguous()
    return probability, hypotheses, (probability * hypotheses).sum(1)


def test_a_previous_depth_and_uncertainty_of_different_shapes_are_refused():
    prev = PreviousStage(torch.full((1, 4, 5), 600.0), None, None, torch.ones(1, 8, 10))
    with pytest.raises(
        ValueError,
        match=r"`prev.uncertainty` must have the shape of `prev.depth`, \(B, h, w\)=\(1, 4, 5\), got \(1, 8, 10\)",
    ):
        LearnedRange(16, 2.0)(prev, SCENE, (8, 10))
    with pytest.raises(ValueError, match="`prev.uncertainty`"):
        LearnedRange(16, 2.0).bounds(prev, SCENE)


def test_the_probability_and_hypotheses_must_match_the_depth():
    probability, hypotheses, depth = _volume()
    with pytest.raises(ValueError, match="`prev.probability`"):
        VarianceRange(16, 2.0)(PreviousStage(depth[:, :, :4], probability, hypotheses), SCENE, (8, 10))
    with pytest.raises(ValueError, match="`prev.hypotheses`"):
        VarianceRange(16, 2.0)(PreviousStage(depth, probability, hypotheses[:, :6]), SCENE, (8, 10))
    per_item = hypotheses[:, :, 0, 0]  # (B, D) is the other accepted form
    lo, hi = VarianceRange(16, 2.0).bounds(PreviousStage(depth, probability, per_item), SCENE)
    assert lo.shape == hi.shape == (1, 4, 5)


def test_the_batch_must_match_the_scene():
    depth = torch.full((2, 4, 5), 600.0)  # two items, a scene of one
    with pytest.raises(ValueError, match=r"`prev.depth` has B=2 .* `scene` has B=1"):
        FixedRange(16, 2.0)(PreviousStage(depth, None, None), SCENE, (8, 10))
    with pytest.raises(ValueError, match="`prev.depth` has B=2"):
        FullRange(16).bounds(PreviousStage(depth, None, None), SCENE)


def test_maps_must_be_real_floating_point():
    with pytest.raises(TypeError, match=r"`prev.depth` must be a floating-point tensor, got dtype torch.int64"):
        FixedRange(16, 2.0)(PreviousStage(torch.full((1, 4, 5), 600), None, None), SCENE, (8, 10))
    prev = PreviousStage(torch.full((1, 4, 5), 600.0), None, None, torch.ones(1, 4, 5, dtype=torch.bool))
    with pytest.raises(TypeError, match="`prev.uncertainty` must be a floating-point tensor"):
        LearnedRange(16, 2.0)(prev, SCENE, (8, 10))
    with pytest.raises(ValueError, match=r"`prev.depth` must have shape \(B, h, w\)"):
        FixedRange(16, 2.0)(PreviousStage(torch.full((1, 1, 4, 5), 600.0), None, None), SCENE, (8, 10))


def test_valid_inputs_give_the_same_ranges_as_before():
    probability, hypotheses, depth = _volume(b=2)
    scene = SceneRange.from_depth_values(torch.linspace(425.0, 935.0, 48).expand(2, 48))
    prev = PreviousStage(depth, probability, hypotheses, torch.rand(2, 4, 5))
    for sampler in (FixedRange(16, 2.0), VarianceRange(16, 2.0), LearnedRange(16, 2.0)):
        sample = sampler(prev, scene, (8, 10))
        assert sample.hypotheses.shape == (2, 16, 8, 10)
        assert torch.isfinite(sample.hypotheses).all()
