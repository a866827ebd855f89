"""The inference, chunked, autograd and streamed paths of the variances over the views that see each sample.

Both ``"visible_variance"`` and ``"view_weighted_variance"`` must give the same volume on every path, and
that volume must be their per-sample loop's (the naive references of their own test modules).
"""

import pytest
import torch

from mvsblocks.cost import cost_volume
from mvsblocks.cost.fused import fused_cost_volume_block
from mvsblocks.nn import ConvNormAct3d
from tests.cost.test_view_weighted_variance import _naive_view_weighted
from tests.cost.test_visible_variance import _naive_visible_variance, _wide_rig

NAIVE = {"visible_variance": _naive_visible_variance, "view_weighted_variance": _naive_view_weighted}


@pytest.mark.parametrize("aggregation", list(NAIVE))
@pytest.mark.parametrize("grad", [False, True])
def test_chunks_per_pixel_hypotheses_and_autograd_agree(aggregation, grad):
    torch.manual_seed(2)
    features = torch.rand(1, 3, 3, 6, 10, dtype=torch.float64)
    P = _wide_rig(3)
    hyp = 1.5 + 4 * torch.rand(1, 5, 6, 10, dtype=torch.float64)
    with torch.no_grad():
        whole = cost_volume(features, P, hyp, aggregation, depth_chunk=5)
        chunked = cost_volume(features, P, hyp, aggregation, depth_chunk=2)
    with torch.set_grad_enabled(grad):
        trained = cost_volume(features.clone().requires_grad_(grad), P, hyp, aggregation)
    assert torch.equal(whole, chunked)
    assert trained.requires_grad == grad and torch.allclose(trained.detach(), whole, atol=1e-12)
    assert torch.allclose(whole, NAIVE[aggregation](features, P, hyp), atol=1e-12)


@pytest.mark.parametrize("aggregation", list(NAIVE))
def test_gradcheck(aggregation):
    features = torch.rand(1, 3, 2, 4, 6, dtype=torch.float64, requires_grad=True)
    P = _wide_rig(3, H=4, W=6)
    hyp = torch.tensor([[2.0, 3.0]], dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda f: cost_volume(f, P, hyp, aggregation), (features,))


@pytest.mark.parametrize("aggregation", list(NAIVE))
def test_streamed_first_block_equals_the_block_of_the_whole_volume(aggregation):
    features = torch.rand(1, 3, 4, 6, 10, dtype=torch.float64)
    P = _wide_rig(3)
    hyp = torch.linspace(1.5, 6.0, 5, dtype=torch.float64)[None]
    block = ConvNormAct3d(4, 5).double().eval()
    with torch.no_grad():
        expected = block(cost_volume(features, P, hyp, aggregation))
        out = fused_cost_volume_block(features, P, hyp, block, aggregation, planes_per_chunk=2)
    assert torch.allclose(out, expected, atol=1e-12)
