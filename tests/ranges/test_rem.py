from functools import partial

import pytest
import torch
from torch import nn

from mvsblocks import REM, RangeEstimationModule
from tests.models.reference import official_shapes


def _official_rem_keys(index: int) -> dict[str, tuple[int, ...]]:
    keys = official_shapes("ddrnet", f"REM.{index}.")  # vendored; a missing file fails
    assert keys, index
    return keys


def test_alias():
    assert REM is RangeEstimationModule


@pytest.mark.parametrize("train", [True, False])
def test_shape_and_official_value_range(train):
    rem = REM(48).train(train)
    prob = torch.softmax(torch.randn(2, 48, 8, 10), dim=1)
    c = rem(prob)
    assert c.shape == (2, 8, 10)
    assert (c >= 0.5).all() and (c < 1).all()  # BN + ReLU before the sigmoid


def test_plain_last_layer_spans_below_one_half():
    rem = REM(32, plain_last=True)
    with torch.no_grad():
        rem.conv4.bias.fill_(-3.0)
    c = rem(torch.softmax(torch.randn(1, 32, 8, 8), 1))
    assert (c > 0).all() and (c < 0.5).all()


@pytest.mark.parametrize("index, depth", [(0, 48), (1, 32)])
def test_parameter_names_and_shapes_match_official(index, depth):
    own = {k: tuple(v.shape) for k, v in REM(depth).state_dict().items()}
    assert own == _official_rem_keys(index)


def test_input_is_detached_by_default():
    prob = torch.softmax(torch.randn(1, 8, 4, 4), 1).requires_grad_()
    REM(8)(prob).sum().backward()
    assert prob.grad is None
    prob2 = prob.detach().clone().requires_grad_()
    REM(8, detach=False)(prob2).sum().backward()
    assert prob2.grad is not None


def test_injectable_layers():
    rem = REM(8, norm_layer=lambda c: nn.GroupNorm(1, c), act_layer=nn.GELU)
    assert isinstance(rem.conv0.bn, nn.GroupNorm) and isinstance(rem.conv0.act, nn.GELU)
    assert rem(torch.rand(1, 8, 4, 4)).shape == (1, 4, 4)


def test_wrong_depth_channels_named():
    with pytest.raises(ValueError, match=r"`probability` must have shape \(B, 48, H, W\)"):
        REM(48)(torch.rand(1, 32, 4, 4))


def test_gradcheck_rem_parameters_and_input():
    rem = REM(4, base_channels=2, detach=False).double().eval()
    prob = torch.softmax(torch.randn(1, 4, 5, 6, dtype=torch.float64), 1).requires_grad_()
    assert torch.autograd.gradcheck(lambda p: rem(p), (prob,), atol=1e-6)


@pytest.mark.parametrize("groups", [2, 4])
def test_group_norm_applies_where_it_is_valid(groups):
    """GroupNorm(g) cannot take the 1-channel last block: the first four blocks get it, the last conv a bias."""
    rem = RangeEstimationModule(16, norm_layer=partial(nn.GroupNorm, groups))
    for index in range(4):
        assert isinstance(getattr(rem, f"conv{index}").bn, nn.GroupNorm)
    assert isinstance(rem.conv4.bn, nn.Identity) and rem.conv4.conv.bias is not None
    c = rem(torch.softmax(torch.randn(2, 16, 6, 7), 1))
    assert c.shape == (2, 6, 7) and bool(((c >= 0.5) & (c < 1)).all())  # ReLU then sigmoid
    one_group = RangeEstimationModule(16, norm_layer=partial(nn.GroupNorm, 1))  # valid for one channel: kept
    assert isinstance(one_group.conv4.bn, nn.GroupNorm)
