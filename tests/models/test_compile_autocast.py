"""torch.compile and bf16 autocast work at toy size (speed is measured in benchmarks/).

The default run traces the whole model with Dynamo in one graph (``fullgraph=True``, the ``aot_eager``
backend: no graph break, AOT autograd's functionalisation) in seconds; the inductor code generation of
the same model takes over a minute on a cold cache, so it is in the slow set (``pytest -m slow``).
"""

import pytest
import torch

from mvsblocks.models import DDRNet
from tests.models._toy import toy_inputs


@pytest.fixture(scope="module")
def setup():
    torch.manual_seed(0)
    model = DDRNet().eval()
    imgs, cams, dv = toy_inputs(H=32, W=32)
    with torch.no_grad():
        reference = model(imgs, cams, dv)
    return model, (imgs, cams, dv), reference


def test_bf16_autocast_runs_and_stays_close(setup):
    model, inputs, reference = setup
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        out = model(*inputs)
    assert torch.isfinite(out.depth).all()
    assert out.stages[0].probability.dtype == torch.float32  # softmax and regression stay in float32
    # bf16 convolutions perturb the random-weight network; depths stay within the sweep and near fp32
    rel = (out.stages[0].depth - reference.stages[0].depth).abs().median() / reference.stages[0].depth.abs().median()
    assert rel < 2e-2


def test_the_whole_model_traces_in_one_graph_and_matches_eager(setup):
    model, inputs, reference = setup
    torch._dynamo.reset()
    traced = torch.compile(model, dynamic=False, backend="aot_eager", fullgraph=True)
    with torch.no_grad():
        out = traced(*inputs)
    assert torch.allclose(out.depth, reference.depth, atol=1e-2, rtol=1e-4)


@pytest.mark.slow
def test_torch_compile_matches_eager(setup):
    model, inputs, reference = setup
    torch._dynamo.reset()
    compiled = torch.compile(model, dynamic=False)
    with torch.no_grad():
        out = compiled(*inputs)
    assert torch.allclose(out.depth, reference.depth, atol=1e-2, rtol=1e-4)
