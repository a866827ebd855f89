"""Training on the one-pass kernel: its volume and gradients against autograd through ``grid_sample`` (float64)."""

import pytest
import torch

from mvsblocks.cost import CostVolume, cost_volume
from mvsblocks.cost.native import native_warp_available
from mvsblocks.cost.native.variance_function import native_variance_autograd
from mvsblocks.cost.volume import prepare_cost_volume
from mvsblocks.nn import set_kernels
from tests.cost.test_cost_volume import _naive_variance, _rig

pytestmark = pytest.mark.skipif(not native_warp_available(), reason="no C++ compiler: the PyTorch path runs")


@pytest.mark.parametrize("V", [2, 3, 4])
@pytest.mark.parametrize("per_pixel", [False, True])
def test_volume_and_gradients_equal_autograd_of_the_textbook_variance(V, per_pixel):
    torch.manual_seed(V)
    B, C, H, W, D = 2, 5, 9, 12, 4
    base = torch.rand(B, V, C, H, W)
    P = _rig(B=B, V=V, H=H, W=W)
    hypotheses = torch.linspace(1.0, 6.0, D)[None].repeat(B, 1)
    if per_pixel:
        hypotheses = hypotheses[..., None, None] * (0.8 + 0.4 * torch.rand(B, 1, H, W))
    upstream = torch.randn(B, C, D, H, W)

    reference = base.double().requires_grad_()
    expected = _naive_variance(reference, P.double(), hypotheses.double())
    (expected * upstream.double()).sum().backward()

    features = base.clone().requires_grad_()
    got = native_variance_autograd(features, prepare_cost_volume(features, P, native=True).native, hypotheses)
    (got * upstream).sum().backward()
    assert torch.allclose(got.double(), expected, atol=2e-6, rtol=1e-5)
    assert torch.allclose(features.grad.double(), reference.grad, atol=2e-5, rtol=1e-4)


def test_the_clamp_blocks_the_gradient_where_rounding_went_negative():
    """Identical views: Var is 0 up to rounding; where the raw value was negative no gradient passes."""
    features = torch.rand(1, 1, 3, 8, 16).expand(1, 3, 3, 8, 16).clone().requires_grad_()
    P = _rig(V=1).expand(1, 3, 4, 4)
    volume = native_variance_autograd(features, prepare_cost_volume(features, P, native=True).native, torch.ones(1, 2))
    volume.sum().backward()
    assert volume.min() >= 0 and torch.isfinite(features.grad).all()
    assert features.grad.abs().max() < 1e-5  # d Var / d x = 2 (x - mean) / V = 0 for identical views


def test_the_fast_cost_volume_trains_through_the_kernel_with_the_plain_gradients():
    torch.manual_seed(0)
    base, P = torch.rand(1, 3, 4, 8, 16), _rig(V=3)
    hypotheses = torch.linspace(1.0, 5.0, 6)[None]
    grads = {}
    for mode in ("plain", "fast"):
        features = base.clone().requires_grad_()
        volume = set_kernels(CostVolume(), mode)(features, P, hypotheses)
        assert volume.grad_fn.name() == (
            "NativeVarianceFunctionBackward" if mode == "fast" else "VarianceCostFunctionBackward"
        )
        (volume * torch.linspace(-1, 1, volume.numel()).view_as(volume)).sum().backward()
        grads[mode] = features.grad
    assert torch.allclose(grads["fast"], grads["plain"], atol=1e-6)
    with torch.no_grad():
        assert torch.allclose(cost_volume(base, P, hypotheses, native=True, memory_format=torch.channels_last_3d),
                              cost_volume(base, P, hypotheses), atol=1e-6)  # fmt: skip
