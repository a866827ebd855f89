"""DDRNetConfig rejects bad values where it is made, naming the field; per-stage tuples match the stage count."""

import pytest

from mvsblocks.models import DDRNetConfig

NAN, INF = float("nan"), float("inf")

BAD = [
    ("interval_ratios", (4.0, 0.0, 1.0)),
    ("interval_ratios", (4.0, NAN, 1.0)),
    ("interval_ratios", (4.0, 2.0)),
    ("range_scale", -1.5),
    ("range_scale", NAN),
    ("range_lambda", 0.0),
    ("range_lambda", INF),
    ("fixed_scale", 0.0),
    ("variance_lambda", -0.1),
    ("depth_loss_weights", (0.5, -1.0, 2.0)),
    ("depth_loss_weights", (0.5, 1.0, NAN)),
    ("depth_loss_weights", (0.0, 1.0, 2.0)),
    ("depth_loss_weights", (0.5, 1.0)),
    ("refined_loss_weights", (-3.0, 0.0)),
    ("refined_loss_weights", (NAN,)),
    ("refined_loss_weights", (3.0, 0.0, 1.0)),  # the last stage passes no range on
    ("feature_channels", 0),
    ("feature_channels", 8.5),
    ("regularizer_channels", (8, 0, 8)),
    ("regularizer_channels", (8, 8)),
    ("rem_channels", -8),
    ("groups", (8, 0, 4)),
    ("groups", (8, 8)),
    ("soft_temperature", 0.0),
    ("soft_temperature", NAN),
    ("clamp_eps", 0.0),
    ("clamp_eps", -1e-10),
    ("num_hypotheses", (48, 0, 8)),
    ("num_hypotheses", (48, 30, 8)),
    ("num_hypotheses", ()),
]


@pytest.mark.parametrize("field, value", BAD)
def test_bad_values_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"`{field}`"):
        DDRNetConfig(**{field: value})


def test_valid_edges_are_accepted():
    assert DDRNetConfig(refined_loss_weights=()).refined_loss_weights == ()
    assert DDRNetConfig(refined_loss_weights=(1.0,)).refined_loss_weights == (1.0,)  # missing entries count as 0
    assert DDRNetConfig(range_lambda=2.0, soft_temperature=0.5).range_lambda == 2.0
    two = DDRNetConfig(
        num_hypotheses=(32, 8),
        interval_ratios=(2.0, 1.0),
        depth_loss_weights=(1.0, 2.0),
        refined_loss_weights=(3.0,),
        regularizer_channels=(8, 8),
        groups=(8, 4),
    )
    assert two.num_stages == 2


def test_replace_and_presets_are_validated_too():
    with pytest.raises(ValueError, match="`clamp_eps`"):
        DDRNetConfig().replace(clamp_eps=NAN)
    with pytest.raises(ValueError, match="`fixed_scale`"):
        DDRNetConfig.official_casmvsnet(fixed_scale=-1.0)
