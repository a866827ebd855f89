"""A model cast to float64, float16 or bfloat16 runs in that dtype; a dtype clash with the inputs is a clear error.

Oracle: the float32 model with the same weights. float64 must agree to float32 rounding; the half types
run their convolutions in half precision (geometry and regression stay float32), so they agree loosely.
"""

import itertools

import pytest
import torch

from mvsblocks.models import DDRNet, DDRNetConfig
from tests.models._toy import toy_inputs

DTYPES = (torch.float32, torch.float64, torch.float16, torch.bfloat16)
TOLERANCE = {torch.float32: 0.0, torch.float64: 1e-4, torch.float16: 2e-2, torch.bfloat16: 5e-2}


@pytest.fixture(scope="module")
def reference():
    torch.manual_seed(0)
    model = DDRNet(DDRNetConfig(num_hypotheses=(16, 8, 8))).eval()
    imgs, cams, dv = toy_inputs(H=32, W=32)
    with torch.no_grad():
        out = model(imgs, cams, dv)
    return model, (imgs, cams, dv), out


def _cast(model: DDRNet, dtype: torch.dtype) -> DDRNet:
    copy = DDRNet(model.config)
    copy.load_state_dict(model.state_dict())
    return copy.to(dtype).eval()


@pytest.mark.parametrize("model_dtype, input_dtype", list(itertools.product(DTYPES, DTYPES)))
def test_every_model_and_input_dtype(reference, model_dtype, input_dtype):
    model, (imgs, cams, dv), expected = reference
    net = _cast(model, model_dtype)
    if model_dtype != input_dtype:
        with torch.no_grad(), pytest.raises(TypeError, match=f"`imgs` is {input_dtype} but the model's parameters"):
            net(imgs.to(input_dtype), cams, dv)
        return
    with torch.no_grad():
        out = net(imgs.to(input_dtype), cams, dv)
    assert all(p.dtype == model_dtype for p in net.parameters())  # nothing was cast back
    geometry = torch.float64 if model_dtype == torch.float64 else torch.float32
    assert out.depth.dtype == geometry and out.stages[0].probability.dtype == geometry
    assert out.stages[0].uncertainty.dtype == model_dtype  # the REM ran in the model's dtype
    for stage, ref in zip(out.stages, expected.stages):
        assert torch.isfinite(stage.depth).all()
        rel = ((stage.depth.float() - ref.depth).abs().median() / ref.depth.median()).item()
        assert rel <= TOLERANCE[model_dtype]


@pytest.mark.parametrize("model_dtype", [torch.float64, torch.float16, torch.bfloat16])
def test_training_step_in_each_dtype(reference, model_dtype):
    """Gradients in the model's dtype, finite, and of the float32 gradients' size.

    The half types' gradients differ from float32's (depth ranges move with rounding), so the oracle is
    loose: no entry beyond 20× the float32 gradient's largest magnitude (PyTorch's broken bfloat16 3D
    weight gradient gave 1e35 here; see :mod:`mvsblocks.nn.kernels`).
    """
    model, (imgs, cams, dv), _ = reference
    grads = {}
    for dtype in (torch.float32, model_dtype):
        net = _cast(model, dtype).train()
        net(imgs.to(dtype), cams, dv).depth.float().mean().backward()
        grads[dtype] = {name: p.grad for name, p in net.named_parameters() if p.grad is not None}
    assert grads[model_dtype].keys() == grads[torch.float32].keys()
    for name, grad in grads[model_dtype].items():
        assert grad.dtype == model_dtype and torch.isfinite(grad).all(), name
        bound = 20 * grads[torch.float32][name].abs().max().item() + 1e-6
        assert grad.abs().max().item() <= bound, name


def test_cameras_and_depth_values_are_cast_to_the_geometry_dtype(reference):
    model, (imgs, cams, dv), expected = reference
    with torch.no_grad():
        out = model(imgs, cams.to(torch.float64), dv.double())  # documented: cast, not refused
    assert out.depth.dtype == torch.float32
    assert torch.allclose(out.depth, expected.depth, atol=1e-3)
    half = _cast(model, torch.bfloat16)
    with torch.no_grad():  # float32 depth values stay increasing (a bfloat16 copy of 192 planes would not)
        assert torch.isfinite(half(imgs.to(torch.bfloat16), cams, dv).depth).all()
