"""The β a sampler gets at any stage count: DDRNetConfig derives it (no rule in the trainer)."""

from mvsblocks.models import DDRNetConfig


def test_the_sampler_gives_a_two_stage_model_a_valid_beta():
    two = {"num_hypotheses": (16, 8), "interval_ratios": (2.0, 1.0), "depth_loss_weights": (1.0, 2.0)}
    two.update(regularizer_channels=(8, 8), groups=(8, 4))
    assert DDRNetConfig(**two, sampler="learned").refined_loss_weights == (3.0,)
    assert DDRNetConfig(**two, sampler="fixed").refined_loss_weights == ()
