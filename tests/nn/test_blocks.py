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
    set_kernels,
)
from mvsblocks.nn import kernels as kernel_module
from mvsblocks.nn.kernels import OneDnnConv2d, OneDnnConv3d, OneDnnConvTranspose3d, apply_conv, kernels_of
from tests.models.reference import official_shapes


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
    set_kernels(block.float(), "fast")
    assert block.kernels == "fast" and block.folds()
    with torch.no_grad():
        folded = block(x)
    assert torch.allclose(folded.double(), expected, atol=1e-5)
    block.train()
    assert not block.folds()  # batch statistics cannot be folded
    assert set_kernels(block, "plain").kernels == "plain" and kernels_of(block) == "plain"


@pytest.mark.parametrize("shape", [(1, 8, 8, 16, 24), (1, 8, 8, 64, 16)])  # the second: conv11 in 4 row bands
def test_onednn_path_equals_default_path(shape):
    torch.manual_seed(0)
    net = CostRegularizer3d(8).eval()
    _randomise_bn(net)
    x = torch.rand(*shape)
    with torch.no_grad():
        expected = net(x)  # as built: the plain modules
        set_kernels(net, "fast")
        assert type(net.conv0.conv) is OneDnnConv3d and type(net.conv11.conv) is OneDnnConvTranspose3d
        assert type(net.prob) is OneDnnConv3d and net.kernels == "fast"
        fast = net(x)
    assert torch.allclose(fast, expected, atol=1e-4, rtol=1e-4)


def test_conversion_keeps_parameters_state_dict_and_training():
    """Oracle: the plain module. The fast form has the same parameter objects, keys and gradients."""
    torch.manual_seed(0)
    net = FeaturePyramid()
    params = [id(p) for p in net.parameters()]
    image = torch.rand(2, 3, 32, 32)
    plain_grads = torch.autograd.grad(sum(f.square().mean() for f in net(image)), list(net.parameters()))
    net.eval()  # the running statistics stay as they are from here
    state = {k: v.clone() for k, v in net.state_dict().items()}
    set_kernels(net, "fast")
    assert type(net.out1) is OneDnnConv2d and type(net.conv0[0].conv) is OneDnnConv2d
    assert [id(p) for p in net.parameters()] == params
    assert net.state_dict().keys() == state.keys()
    assert all(torch.equal(v, state[k]) for k, v in net.state_dict().items())
    net.train()
    fast_grads = torch.autograd.grad(sum(f.square().mean() for f in net(image)), list(net.parameters()))
    net.eval()
    state = {k: v.clone() for k, v in net.state_dict().items()}
    for a, b in zip(fast_grads, plain_grads):
        assert torch.allclose(a, b, rtol=1e-4, atol=1e-6)
    copy = FeaturePyramid()
    set_kernels(copy.eval(), "fast").load_state_dict(net.state_dict())  # round-trips between the forms
    assert all(torch.equal(v, state[k]) for k, v in copy.state_dict().items())
    with torch.no_grad():
        assert all(torch.allclose(a, b, atol=1e-5) for a, b in zip(copy(image), net(image)))


def test_moving_off_float32_gives_back_the_plain_kernels_and_bad_modes_are_refused():
    block = set_kernels(ConvNormAct3d(2, 4), "fast")
    assert type(block.conv) is OneDnnConv3d
    block.double()
    assert type(block.conv) is nn.Conv3d  # oneDNN's twin is float32-only
    assert type(set_kernels(block, "fast").conv) is nn.Conv3d  # float64 stays on PyTorch's kernel
    with pytest.raises(ValueError, match="mode"):
        set_kernels(block, "turbo")
    with pytest.raises(TypeError, match="module"):
        set_kernels(torch.rand(1), "fast")


def test_grad_path_uses_onednn_with_autograd(monkeypatch):
    block = ConvNormAct2d(3, 4)
    x = torch.rand(2, 3, 8, 8, requires_grad=True)
    expected = torch.autograd.grad(block(x).sum(), (x, block.conv.weight))  # oracle: the plain block
    calls = []
    kernel = torch.ops.mkldnn._convolution_pointwise
    monkeypatch.setattr(torch.ops.mkldnn, "_convolution_pointwise", lambda *a: calls.append(1) or kernel(*a))
    set_kernels(block, "fast")
    got = torch.autograd.grad(block(x).sum(), (x, block.conv.weight))
    assert calls and all(torch.allclose(a, b, rtol=1e-4, atol=1e-5) for a, b in zip(got, expected))


@pytest.mark.parametrize("mode", ["fast", "plain"])
@pytest.mark.parametrize("cls", [ConvNormAct3d, ConvTransposeNormAct3d])
def test_bfloat16_3d_weight_gradients_equal_float32_ones(cls, mode, monkeypatch):
    """Depth 2 with 32 channels: a shape where PyTorch's own bfloat16 weight gradient is wrong (1e35).

    Oracle: the same bfloat16 values convolved in float32 by ``torch.nn.functional`` directly.
    """
    torch.manual_seed(0)
    block = set_kernels(cls(32, 32, norm_layer=None, act_layer=None).bfloat16(), mode)
    x = torch.randn(1, 32, 2, 8, 8).bfloat16()
    upcasts = _record_upcasts(monkeypatch)
    y = block(x)
    assert upcasts == [True]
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
        block(x)
    assert upcasts == [True, False]


def _record_upcasts(monkeypatch) -> list[bool]:
    """Record, for every library convolution on PyTorch's kernel, whether it takes the bfloat16 upcast."""
    upcasts: list[bool] = []
    decide = kernel_module._bfloat16_3d_weight_grad
    monkeypatch.setattr(
        kernel_module, "_bfloat16_3d_weight_grad", lambda x, w: upcasts.append(decide(x, w)) or decide(x, w)
    )
    return upcasts


@pytest.mark.parametrize("padding_mode", ["reflect", "replicate", "circular"])
def test_padded_modes_take_the_kernels(padding_mode, monkeypatch):
    """A reflect/replicate/circular block pads by ``F.pad`` and then takes its kernel (the bfloat16 fix too).

    Oracle: ``F.pad`` in the mode, then ``F.conv3d`` in float32 on the same bfloat16 values.
    """
    torch.manual_seed(0)
    block = ConvNormAct3d(32, 32, norm_layer=None, act_layer=None, padding_mode=padding_mode).bfloat16()
    x = torch.randn(1, 32, 2, 8, 8).bfloat16()
    upcasts = _record_upcasts(monkeypatch)
    y = block(x)
    assert upcasts == [True]  # PyTorch's own bfloat16 weight gradient is wrong for some shapes
    grad = (torch.randn(y.shape) * 1e-3).bfloat16()
    y.backward(grad)
    weight = block.conv.weight.detach().float().requires_grad_()
    ref = F.conv3d(F.pad(x.float(), (1,) * 6, mode=padding_mode), weight, block.conv.bias.float())
    ref.backward(grad.float())
    assert y.dtype == torch.bfloat16 and torch.allclose(y.float(), ref, atol=1e-2, rtol=1e-2)
    assert (block.conv.weight.grad.float() - weight.grad).abs().max() <= 1e-2 * weight.grad.abs().max()
    conv = torch.nn.Conv2d(3, 4, 3, padding="same", padding_mode=padding_mode)  # float32: nn.Conv2d is the oracle
    image = torch.rand(2, 3, 7, 9)
    with torch.no_grad():
        expected = conv(image)
        for mode in ("fast", "plain"):
            assert torch.allclose(apply_conv(set_kernels(conv, mode), image), expected, atol=1e-5)
            assert torch.allclose(conv(image), expected, atol=1e-5)


@pytest.mark.parametrize("height", [1, 2, 5])
def test_row_bands_of_the_transposed_block_equal_its_forward(height):
    torch.manual_seed(0)
    block = ConvTransposeNormAct3d(4, 3, stride=2, output_padding=1).eval()
    _randomise_bn(block)
    assert block.can_slice_rows() and not block.train().can_slice_rows()
    block.eval()
    x = torch.randn(1, 4, 2, height, 5)
    with torch.no_grad():
        whole = block(x)  # the oracle: PyTorch's own transposed convolution of the whole volume
        set_kernels(block, "fast")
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
    with torch.no_grad():
        assert torch.isnan(set_kernels(net, mode)(x)).any()
        assert torch.isnan(set_kernels(ConvNormAct2d(4, 4).eval(), mode)(x[:, :, 4])).any()
