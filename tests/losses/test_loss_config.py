"""Loss configuration is validated where it is made: weights, their lengths, eps, beta, soft_temperature."""

import pytest
import torch

from mvsblocks.losses import ClampRefinedDepthLoss, MultiStageDepthLoss, cas_mvsnet_loss, clamp_refined_depth

BAD_NUMBERS = [-1.0, float("nan"), float("inf"), -float("inf")]


def _toy(num_stages=3):
    outputs = {f"stage{i}": {"depth": torch.full((1, 4, 4), 600.0)} for i in range(1, num_stages + 1)}
    gt = {k: torch.full((1, 4, 4), 601.0) for k in outputs}
    mask = {k: torch.ones(1, 4, 4) for k in outputs}
    return outputs, gt, mask


@pytest.mark.parametrize("dlossw", [[1.0, 1.0], [1.0, 1.0, 1.0, 1.0], []])
def test_dlossw_of_the_wrong_length_is_an_error(dlossw):
    outputs, gt, mask = _toy()
    with pytest.raises(ValueError, match=r"`dlossw` must have one weight per stage \(3\)"):
        cas_mvsnet_loss(outputs, gt, mask, dlossw=dlossw)
    with pytest.raises(ValueError, match=r"`dlossw` must have one weight per stage \(3\)"):
        MultiStageDepthLoss(dlossw=dlossw)(outputs, gt, mask)


def test_default_dlossw_on_two_stage_outputs_is_an_error():
    with pytest.raises(ValueError, match=r"`dlossw` must have one weight per stage \(2\)"):
        MultiStageDepthLoss()(*_toy(2))


def test_refined_weights_may_be_shorter_never_longer():
    outputs, gt, mask = _toy()
    for beta in [(), (3.0,), (3.0, 0.0), (3.0, 0.0, 0.0), None]:
        total, _ = MultiStageDepthLoss(refined_weights=beta)(outputs, gt, mask)
        assert total.item() == pytest.approx(3.5 * 0.5)
    with pytest.raises(ValueError, match=r"`refined_weights` may have at most one weight per stage \(3\), got 4"):
        MultiStageDepthLoss(refined_weights=(3.0, 0.0, 0.0, 1.0))(outputs, gt, mask)
    with pytest.raises(ValueError, match=r"`refined_weights` may have at most one weight per stage \(3\)"):
        cas_mvsnet_loss(outputs, gt, mask, dlossw=[1, 1, 1], refined_weights=[1, 1, 1, 1])


def test_one_call_form_a_refined_list_is_refused():
    """The loss takes (outputs, depth_gt_ms, mask_ms, dlossw=...) only: the refined depths come from the outputs."""
    outputs, gt, mask = _toy(2)
    refined = [torch.zeros(1, 4, 4)]
    with pytest.raises(TypeError, match=r"expected loss\(outputs, depth_gt_ms, mask_ms, dlossw=...\)"):
        cas_mvsnet_loss(outputs, refined, gt, mask)
    with pytest.raises(TypeError, match=r"expected loss\(outputs, depth_gt_ms, mask_ms"):
        MultiStageDepthLoss(dlossw=(1.0, 1.0))(outputs, refined, gt)


@pytest.mark.parametrize("bad", BAD_NUMBERS)
def test_bad_weights_are_rejected_naming_the_argument(bad):
    outputs, gt, mask = _toy()
    with pytest.raises(ValueError, match=r"`dlossw\[1\]` must be a finite number >= 0"):
        MultiStageDepthLoss(dlossw=(0.5, bad, 2.0))
    with pytest.raises(ValueError, match=r"`dlossw\[2\]` must be a finite number >= 0"):
        cas_mvsnet_loss(outputs, gt, mask, dlossw=[0.5, 1.0, bad])
    with pytest.raises(ValueError, match=r"`refined_weights\[0\]` must be a finite number >= 0"):
        MultiStageDepthLoss(refined_weights=(bad, 0.0))


@pytest.mark.parametrize("bad", BAD_NUMBERS)
@pytest.mark.parametrize("name", ["eps", "beta"])
def test_bad_eps_and_beta_are_rejected(bad, name):
    pattern = rf"`{name}` must be a finite number >= 0"
    with pytest.raises(ValueError, match=pattern):
        MultiStageDepthLoss(**{name: bad})
    with pytest.raises(ValueError, match=pattern):
        ClampRefinedDepthLoss(**{name: bad})


@pytest.mark.parametrize("bad", [*BAD_NUMBERS, 0.0])
def test_bad_soft_temperature_is_rejected(bad):
    pattern = r"`soft_temperature` must be a finite number > 0"
    with pytest.raises(ValueError, match=pattern):
        MultiStageDepthLoss(soft_temperature=bad)
    with pytest.raises(ValueError, match=pattern):
        ClampRefinedDepthLoss(soft_temperature=bad)
    p, hyp, bound = torch.softmax(torch.randn(1, 4, 2, 2), 1), torch.linspace(1, 4, 4).expand(1, 4), torch.ones(1, 2, 2)
    with pytest.raises(ValueError, match=pattern):
        clamp_refined_depth(p, hyp, bound, bound + 1, soft_temperature=bad)


@pytest.mark.parametrize("bad", BAD_NUMBERS)
def test_clamp_refined_depth_rejects_bad_eps(bad):
    p, hyp, bound = torch.softmax(torch.randn(1, 4, 2, 2), 1), torch.linspace(1, 4, 4).expand(1, 4), torch.ones(1, 2, 2)
    with pytest.raises(ValueError, match=r"`eps` must be a finite number >= 0"):
        clamp_refined_depth(p, hyp, bound, bound + 1, eps=bad)


def test_non_numeric_weights_are_a_type_error():
    with pytest.raises(TypeError, match="`dlossw` must be a sequence of numbers"):
        MultiStageDepthLoss(dlossw="0.5")
    with pytest.raises(TypeError, match=r"`refined_weights\[0\]` must be a real number"):
        MultiStageDepthLoss(refined_weights=[None])


def test_missing_ground_truth_stage_names_the_dict():
    outputs, gt, mask = _toy()
    del gt["stage2"]
    with pytest.raises(KeyError, match="`depth_gt_ms` has no entry 'stage2'"):
        MultiStageDepthLoss()(outputs, gt, mask)


def test_zero_weights_and_eps_are_valid():
    outputs, gt, mask = _toy()
    total, _ = MultiStageDepthLoss(dlossw=(0.0, 0.0, 0.0), eps=0.0, beta=0.0)(outputs, gt, mask)
    assert total.item() == 0.0
