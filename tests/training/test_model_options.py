"""The trainer's model rule for flat options (the β a --sampler gets) at any stage count."""


def test_the_sampler_rule_gives_a_two_stage_model_a_valid_beta():
    from mvsblocks.training.config import model_from_options

    two = {"num_hypotheses": (16, 8), "interval_ratios": (2.0, 1.0), "depth_loss_weights": (1.0, 2.0)}
    two.update(regularizer_channels=(8, 8), groups=(8, 4))
    assert model_from_options({**two, "sampler": "learned"}).refined_loss_weights == (3.0,)
    assert model_from_options({**two, "sampler": "fixed"}).refined_loss_weights == ()
