"""A whole training step on the fast kernels gives the float64 step's gradients as closely as the plain path does."""

import copy

import pytest
import torch
from torch.utils.data import default_collate

from mvsblocks.models import DDRNet, DDRNetConfig
from mvsblocks.nn import CostRegularizer3d, FeaturePyramid
from mvsblocks.nn.onednn import OneDnnConvolution
from mvsblocks.ranges import RangeEstimationModule
from mvsblocks.synthetic import SyntheticMVSDataset


def _smooth_ddrnet(config: DDRNetConfig) -> DDRNet:
    """DDRNet with SiLU instead of ReLU everywhere (timm-style injected layers).

    A ReLU network's step is not differentiable at its kinks: in float64, perturbing the images by
    1e-7 (relative) moves the default DDRNet's gradients by about 2e-3, so no two float32
    implementations can agree to 1e-4 there. With smooth activations the step is a smooth function and
    float rounding only moves the gradients by rounding.
    """
    act = torch.nn.SiLU
    return DDRNet(
        config,
        feature_net=FeaturePyramid(config.feature_channels, config.num_stages, act_layer=act),
        regularizer_factory=lambda c, k: CostRegularizer3d(c, config.regularizer_channels[k], act_layer=act),
        rem_factory=(
            (lambda d, k: RangeEstimationModule(d, config.rem_channels, config.rem_plain_last, act_layer=act))
            if config.uses_rem
            else None  # a sampler without REM takes no rem_factory
        ),
    )


def _step_gradients(model, mode, batch):
    """One whole training step's parameter gradients (forward, DDR loss, backward) under ``mode``."""
    model.zero_grad(set_to_none=True)
    model.set_kernels(mode)
    out = model(batch["imgs"], batch["proj_matrices"], batch["depth_values"])
    loss, _ = model.loss()(out, batch["depth"], batch["mask"])
    loss.backward()
    return {name: p.grad.clone() for name, p in model.named_parameters() if p.grad is not None}


def _as_float64(value):
    if isinstance(value, dict):
        return {key: _as_float64(item) for key, item in value.items()}
    return value.double() if torch.is_tensor(value) and value.is_floating_point() else value


def _errors(grads, ref) -> dict:
    return {k: (grads[k].double() - ref[k]).abs().max().item() for k in ref}


@pytest.mark.parametrize("batch_size, sampler", [(1, "learned"), (2, "learned"), (2, "fixed")])
def test_fast_step_gradients_equal_plain(batch_size, sampler):
    """Oracle: the float64 step. Each gradient's float32 error on the fast kernels stays within 4× the plain path's.

    Two float32 paths differ by their rounding: the plain path's own error against float64 reaches 2.4e-4
    (relative) for the batch-2 learned step, so a fixed 1e-4 between them would depend on the thread count. The
    bound per parameter is ``4 × max(plain error, 1e-4 × |gradient|) + 1e-5 × the largest gradient of the step``:
    a gradient that is a small sum of large, cancelling terms (REM's last BatchNorm weight, about 5e-4 where the
    largest gradient is 0.16) keeps an absolute error of the step's rounding, not one relative to itself.
    """
    dataset = SyntheticMVSDataset(batch_size, seed=3, num_views=3, height=64, width=96, num_depth=192)
    batch = default_collate([dataset[i] for i in range(batch_size)])
    torch.manual_seed(0)
    model = _smooth_ddrnet(DDRNetConfig(num_hypotheses=(16, 8, 8), sampler=sampler)).train()
    fast_model = copy.deepcopy(model)  # the same weights and BN statistics before the step
    reference = _step_gradients(copy.deepcopy(model).double(), "plain", _as_float64(batch))
    plain = _step_gradients(model, "plain", batch)
    fast = _step_gradients(fast_model, "fast", batch)
    assert plain.keys() == fast.keys() == reference.keys() and len(plain) == len(list(model.parameters()))
    plain_error, fast_error = _errors(plain, reference), _errors(fast, reference)
    largest = max(g.abs().max().item() for g in reference.values())
    for name, g in reference.items():
        bound = 4 * max(plain_error[name], 1e-4 * g.abs().max().item()) + 1e-5 * largest
        assert fast_error[name] <= bound, (name, fast_error[name], plain_error[name], bound)
    for a, b in zip(model.buffers(), fast_model.buffers()):  # train-mode BatchNorm statistics stay exact
        assert torch.allclose(a.float(), b.float(), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("transposed", [False, True])
@pytest.mark.parametrize("shape", [(1, 3, 4, 6, 5), (2, 3, 4, 6, 5), (1, 3, 7, 6)])
def test_onednn_convolution_gradients_match_float64(transposed, shape):
    torch.manual_seed(0)
    dims = len(shape) - 2
    cls = {(2, False): torch.nn.Conv2d, (3, False): torch.nn.Conv3d}.get((dims, transposed))
    if transposed:
        cls = torch.nn.ConvTranspose3d if dims == 3 else torch.nn.ConvTranspose2d
        conv = cls(3, 4, 3, stride=2, padding=1, output_padding=1)
    else:
        conv = cls(3, 4, 3, stride=1, padding=1)
    x = torch.randn(shape, requires_grad=True)
    y = OneDnnConvolution.apply(x, conv.weight, conv.bias, conv)
    upstream = torch.randn_like(y)
    gx, gw, gb = torch.autograd.grad(y, (x, conv.weight, conv.bias), upstream)
    reference = copy.deepcopy(conv).double()
    x64 = x.detach().double().requires_grad_()
    y64 = reference(x64)
    rx, rw, rb = torch.autograd.grad(y64, (x64, reference.weight, reference.bias), upstream.double())
    assert torch.allclose(y.double(), y64, atol=1e-5)
    for mine, exact in ((gx, rx), (gw, rw), (gb, rb)):
        assert mine.shape == exact.shape
        assert ((mine.double() - exact).abs().max() / exact.abs().max()) < 1e-5
