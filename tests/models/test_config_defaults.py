"""DDRNetConfig derives what is left unset: the sampler's preset, then the per-stage defaults of N stages."""

import pytest
import torch

from mvsblocks.models import DDRNet, DDRNetConfig
from mvsblocks.ranges import SAMPLERS
from tests.models._toy import toy_inputs


@pytest.mark.parametrize("stages", [1, 2, 3, 4])
def test_per_stage_defaults_follow_the_stage_count(stages):
    config = DDRNetConfig(num_hypotheses=(32,) * (stages - 1) + (8,))
    up = [stages - 1 - k for k in range(stages)]  # halvings from the full resolution
    assert config.interval_ratios == tuple(2.0**u for u in up)
    assert config.depth_loss_weights == tuple(2.0 / 2**u for u in up)
    assert config.regularizer_channels == (8,) * stages
    assert config.groups == (8,) * (stages - 1) + (4,)
    assert config.refined_loss_weights == (3.0, 0.0)[: stages - 1]


def test_three_stages_are_the_paper_defaults():
    config = DDRNetConfig()
    assert config.interval_ratios == (4.0, 2.0, 1.0) and config.depth_loss_weights == (0.5, 1.0, 2.0)
    assert config.refined_loss_weights == (3.0, 0.0) and config.groups == (8, 8, 4)
    assert config.regularizer_channels == (8, 8, 8)


def test_a_two_stage_model_from_the_hypotheses_alone_runs():
    model = DDRNet(DDRNetConfig(num_hypotheses=(32, 8))).eval()
    imgs, cams, dv = toy_inputs(H=32, W=48)
    with torch.no_grad():
        out = model(imgs, cams, dv)
    assert len(out.stages) == 2 and out.depth.shape == (1, 32, 48)
    gt = {f"stage{k + 1}": s.depth + 1.0 for k, s in enumerate(out.stages)}
    total, _ = model.loss()(out, gt, {k: torch.ones_like(v) for k, v in gt.items()})
    assert torch.isfinite(total)


@pytest.mark.parametrize(
    "field, value",
    [("interval_ratios", (4.0, 2.0, 1.0)), ("depth_loss_weights", (1.0,)), ("regularizer_channels", (8, 8, 8))],
)
def test_explicit_values_of_the_wrong_length_are_errors(field, value):
    with pytest.raises(ValueError, match=rf"`{field}` must have one entry per stage \(2\)"):
        DDRNetConfig(num_hypotheses=(32, 8), **{field: value})
    with pytest.raises(ValueError, match=r"`refined_loss_weights` may have at most one entry per stage"):
        DDRNetConfig(num_hypotheses=(32, 8), refined_loss_weights=(3.0, 0.0))


@pytest.mark.parametrize("sampler", sorted(SAMPLERS))
def test_the_sampler_presets_the_refined_loss(sampler):
    config = DDRNetConfig(sampler=sampler)
    expected = (3.0, 0.0) if SAMPLERS[sampler].needs_uncertainty else ()
    assert config.refined_loss_weights == expected
    assert DDRNetConfig(sampler=sampler, refined_loss_weights=(1.0,)).refined_loss_weights == (1.0,)  # explicit wins


def test_replace_derives_again_what_was_derived_and_keeps_what_was_given():
    config = DDRNetConfig()
    two = config.replace(num_hypotheses=(32, 8))
    assert two.interval_ratios == (2.0, 1.0) and two.refined_loss_weights == (3.0,)
    assert config.replace(sampler="fixed").refined_loss_weights == ()
    given = DDRNetConfig(refined_loss_weights=(1.0, 1.0))
    assert given.replace(sampler="fixed").refined_loss_weights == (1.0, 1.0)
    with pytest.raises(ValueError, match="`interval_ratios` must have one entry per stage"):
        DDRNetConfig(interval_ratios=(4.0, 2.0, 1.0)).replace(num_hypotheses=(32, 8))


def test_sampler_options_reach_the_sampler_and_unknown_ones_are_refused():
    config = DDRNetConfig(sampler="variance", sampler_options={"min_half_width": 3.0})
    model = DDRNet(config)
    assert [s.sampler.min_half_width for s in model.stages[1:]] == [3.0, 3.0]
    assert DDRNet(DDRNetConfig(sampler="fixed", sampler_options={"scale": 0.5})).stages[2].sampler.scale == 0.5
    with pytest.raises(ValueError, match=r"`sampler_options` has 'lam', which is no option of sampler='fixed'"):
        DDRNetConfig(sampler="fixed", sampler_options={"lam": 2.0})
    with pytest.raises(TypeError, match="`sampler_options` must be a mapping"):
        DDRNetConfig(sampler_options=[("scale", 1.0)])
    # another sampler takes other options: replace drops them unless given again
    assert config.replace(sampler="fixed").sampler_options is None


def test_arguments_that_do_not_apply_are_refused():
    with pytest.raises(ValueError, match="`groups` applies only to aggregation='groupwise_correlation'"):
        DDRNetConfig(groups=(4, 4, 4))
    assert DDRNetConfig(aggregation="groupwise_correlation", groups=(4, 4, 4)).groups == (4, 4, 4)
    with pytest.raises(ValueError, match="`range_lambda` does not apply to sampler='fixed'"):
        DDRNetConfig(sampler="fixed", range_lambda=2.0)


def test_the_stage_count_is_that_of_num_hypotheses():
    """Per-stage fields never set the stage count: a length other than num_hypotheses' is an error."""
    with pytest.raises(ValueError, match=r"`interval_ratios` must have one entry per stage \(3\)"):
        DDRNetConfig(interval_ratios=(2.0, 1.0))
    assert DDRNetConfig(num_hypotheses=(48, 32, 32, 8)).interval_ratios == (8.0, 4.0, 2.0, 1.0)
