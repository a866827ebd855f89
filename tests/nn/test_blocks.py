import pytest
import torch
from torch import nn

import mvsblocks.nn.onednn as onednn
from mvsblocks.nn import ConvNormAct2d, ConvNormAct3d, ConvTransposeNormAct3d, CostRegularizer3d, FeaturePyramid
from tests.data.reference import official_shapes


def _official(prefix: str) -> dict[str, tuple[int, ...]]:
    shapes = official_shapes("casmvsnet", prefix)  # vendored; a missing file fails
    assert shapes, prefix
    return shapes


def test_fpn_names_and_shapes_match_official():
    assert {k: tuple(v.shape) for k, v in FeaturePyramid().state_dict().items()} == _official("feature.")


@pytest.mark.parametrize("stage, channels", [(0, 32), (1, 16), (2, 8)])
def test_regularizer_names_and_shapes_match_official(stage, channels):
    own = {k: tuple(v.shape) for k, v in CostRegularizer3d(channels).state_dict().items()}
    assert own == _official(f"cost_regularization.{stage}.")


def test_blocks_report_channels_and_shapes():
    block = ConvNormAct2d(3, 8, 5, stride=2)
    assert (block.in_channels, block.out_channels) == (3, 8) and block.conv.bias is None
    plain = ConvNormAct3d(4, 6, norm_layer=None, act_layer=None)
    assert plain.conv.bias is not None and isinstance(plain.bn, nn.Identity)
    up = ConvTransposeNormAct3d(8, 4, stride=2, output_padding=1)
    assert up(torch.rand(1, 8, 2, 3, 4)).shape == (1, 4, 4, 6, 8)


def _randomise_bn(module):
    with torch.no_grad():
        for m in module.modules():
            if isinstance(m, nn.modules.batchnorm._BatchNorm):
                m.running_mean.uniform_(-0.5, 0.5)
                m.running_var.uniform_(0.5, 2.0)
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.2, 0.2)


@pytest.mark.parametrize("cls, shape", [(ConvNormAct3d, (1, 4, 6, 8, 10)), (ConvTransposeNormAct3d, (1, 4, 3, 4, 5))])
def test_folded_batchnorm_equals_conv_then_bn(cls, shape):
    kwargs = {"stride": 2, "output_padding": 1} if cls is ConvTransposeNormAct3d else {}
    block = cls(4, 6, **kwargs).eval().double()
    _randomise_bn(block)
    x = torch.rand(*shape, dtype=torch.float64)
    with torch.no_grad():
        expected = block.act(block.bn(block.conv(x)))
        block.fold_norm = True
        assert block.can_fold(x)
        folded = block(x)
    assert torch.allclose(folded, expected, atol=1e-12)
    block.train()
    assert not block.can_fold(x)  # batch statistics cannot be folded


def test_onednn_path_equals_default_path(monkeypatch):
    torch.manual_seed(0)
    net = CostRegularizer3d(8).eval()
    _randomise_bn(net)
    x = torch.rand(1, 8, 8, 16, 24)
    with torch.no_grad():
        expected = net(x)
        monkeypatch.setattr(onednn, "MIN_ELEMENTS", 0)
        assert onednn.use_onednn(x, net.conv0.conv.weight)
        fast = net(x.contiguous(memory_format=torch.channels_last_3d))
    assert torch.allclose(fast, expected, atol=1e-4, rtol=1e-4)


def test_grad_path_never_uses_onednn(monkeypatch):
    monkeypatch.setattr(onednn, "MIN_ELEMENTS", 0)
    block = ConvNormAct2d(3, 4)
    assert not onednn.use_onednn(torch.rand(1, 3, 8, 8), block.conv.weight)
    out = block(torch.rand(2, 3, 8, 8, requires_grad=True))
    out.sum().backward()
    assert block.conv.weight.grad is not None
