import pytest
import torch
import torch.nn.functional as F
from torch import nn

from mvsblocks.nn import (
    ConvNormAct2d,
    ConvNormAct3d,
    ConvTransposeNormAct3d,
    CostRegularizer3d,
    FeaturePyramid,
    layers,
    use_kernels,
)
from mvsblocks.nn.kernels import apply_conv, conv_backend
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
    block = cls(4, 6, **kwargs).eval()
    _randomise_bn(block)
    x = torch.rand(*shape)
    reference = block.double()
    with torch.no_grad():
        expected = reference.act(reference.bn(reference.conv(x.double())))  # the unfolded float64 oracle
    block.float()
    with torch.no_grad():
        assert block.can_fold(x)
        folded = block(x)
        with use_kernels("plain"):
            assert not block.can_fold(x)  # plain never folds
    assert torch.allclose(folded.double(), expected, atol=1e-5)
    block.train()
    assert not block.can_fold(x)  # batch statistics cannot be folded


@pytest.mark.parametrize("shape", [(1, 8, 8, 16, 24), (1, 8, 8, 64, 16)])  # the second: conv11 in 4 row bands
def test_onednn_path_equals_default_path(shape):
    torch.manual_seed(0)
    net = CostRegularizer3d(8).eval()
    _randomise_bn(net)
    x = torch.rand(*shape)
    with torch.no_grad():
        with use_kernels("plain"):
            expected = net(x)
        assert conv_backend(x, net.conv0.conv.weight) == "onednn"
        fast = net(x)
    assert torch.allclose(fast, expected, atol=1e-4, rtol=1e-4)


def test_grad_path_uses_onednn_with_autograd():
    block = ConvNormAct2d(3, 4)
    x = torch.rand(2, 3, 8, 8, requires_grad=True)
    assert conv_backend(x, block.conv.weight) == "onednn_autograd"
    with torch.no_grad():
        assert conv_backend(x, block.conv.weight) == "onednn"
    with use_kernels("plain"):
        assert conv_backend(x, block.conv.weight) == "default"
    out = block(x)
    out.sum().backward()
    assert block.conv.weight.grad is not None and x.grad is not None


@pytest.mark.parametrize("mode", ["fast", "plain"])
@pytest.mark.parametrize("cls", [ConvNormAct3d, ConvTransposeNormAct3d])
def test_bfloat16_3d_weight_gradients_equal_float32_ones(cls, mode):
    """Depth 2 with 32 channels: a shape where PyTorch's own bfloat16 weight gradient is wrong (1e35).

    Oracle: the same bfloat16 values convolved in float32 by ``torch.nn.functional`` directly.
    """
    torch.manual_seed(0)
    block = cls(32, 32, norm_layer=None, act_layer=None).bfloat16()
    x = torch.randn(1, 32, 2, 8, 8).bfloat16()
    with use_kernels(mode):
        assert conv_backend(x, block.conv.weight) == "float32_upcast"
        y = block(x)
    grad = (torch.randn(y.shape) * 1e-3).bfloat16()
    y.backward(grad)
    weight = block.conv.weight.detach().float().requires_grad_()
    fn = F.conv_transpose3d if cls is ConvTransposeNormAct3d else F.conv3d
    ref = fn(x.float(), weight, block.conv.bias.float(), padding=1)
    ref.backward(grad.float())
    assert y.dtype == torch.bfloat16 and torch.allclose(y.float(), ref, atol=1e-2, rtol=1e-2)
    scale = weight.grad.abs().max()
    assert (block.conv.weight.grad.float() - weight.grad).abs().max() <= 1e-2 * scale
    with torch.no_grad():  # no gradient wanted: PyTorch's kernel
        assert conv_backend(x, block.conv.weight) == "default"


@pytest.mark.parametrize("padding_mode", ["reflect", "replicate", "circular"])
def test_padded_modes_take_the_kernel_policy(padding_mode, monkeypatch):
    """A reflect/replicate/circular block pads by ``F.pad`` and then follows the policy (the bfloat16 fix too).

    Oracle: ``F.pad`` in the mode, then ``F.conv3d`` in float32 on the same bfloat16 values.
    """
    torch.manual_seed(0)
    block = ConvNormAct3d(32, 32, norm_layer=None, act_layer=None, padding_mode=padding_mode).bfloat16()
    x = torch.randn(1, 32, 2, 8, 8).bfloat16()
    backends = []
    policy = layers.conv_forward

    def recording(conv, x, *args, **kwargs):
        backends.append(conv_backend(x, conv.weight))
        return policy(conv, x, *args, **kwargs)

    monkeypatch.setattr(layers, "conv_forward", recording)
    y = block(x)
    assert backends == ["float32_upcast"]  # PyTorch's own bfloat16 weight gradient is wrong for some shapes
    grad = (torch.randn(y.shape) * 1e-3).bfloat16()
    y.backward(grad)
    weight = block.conv.weight.detach().float().requires_grad_()
    ref = F.conv3d(F.pad(x.float(), (1,) * 6, mode=padding_mode), weight, block.conv.bias.float())
    ref.backward(grad.float())
    assert y.dtype == torch.bfloat16 and torch.allclose(y.float(), ref, atol=1e-2, rtol=1e-2)
    assert (block.conv.weight.grad.float() - weight.grad).abs().max() <= 1e-2 * weight.grad.abs().max()
    conv = torch.nn.Conv2d(3, 4, 3, padding="same", padding_mode=padding_mode)  # float32: nn.Conv2d is the oracle
    image = torch.rand(2, 3, 7, 9)
    for mode in ("fast", "plain"):
        with use_kernels(mode), torch.no_grad():
            assert torch.allclose(apply_conv(conv, image), conv(image), atol=1e-5)


@pytest.mark.parametrize("height", [1, 2, 5])
def test_row_bands_of_the_transposed_block_equal_its_forward(height):
    torch.manual_seed(0)
    block = ConvTransposeNormAct3d(4, 3, stride=2, output_padding=1).eval()
    _randomise_bn(block)
    assert block.can_slice_rows() and not block.train().can_slice_rows()
    block.eval()
    x = torch.randn(1, 4, 2, height, 5)
    with torch.no_grad():
        with use_kernels("plain"):
            whole = block(x)  # the oracle: PyTorch's own transposed convolution of the whole volume
        for start in range(0, 2 * height, 2):
            for stop in range(start + 2, 2 * height + 1, 2):
                part = block.forward_rows(x, start, stop)
                assert torch.allclose(part, whole[:, :, :, start:stop], atol=1e-5), (start, stop)
    with pytest.raises(ValueError, match="even"):
        block.forward_rows(x, 1, 2)


@pytest.mark.parametrize("mode", ["fast", "plain"])
def test_nan_inputs_stay_nan_on_every_kernel_path(mode):
    """oneDNN's fused ReLU maps NaN to 0; the policy must keep PyTorch's NaN-propagating ReLU."""
    net = CostRegularizer3d(4).eval()
    x = torch.rand(1, 4, 8, 16, 16)
    x[0, 0, 4, 8, 8] = float("nan")
    with torch.no_grad(), use_kernels(mode):
        assert torch.isnan(net(x)).any()
        assert torch.isnan(ConvNormAct2d(4, 4).eval()(x[:, :, 4])).any()
