import pytest
import torch

from mvsblocks.cost import cost_volume
from mvsblocks.cost.fused import can_fuse_first_block, fused_cost_volume_block
from mvsblocks.nn import ConvNormAct3d, set_kernels
from tests.cost.test_cost_volume import _rig


@pytest.mark.parametrize("D, chunk", [(1, 1), (2, 1), (3, 1), (8, 1), (2, 2), (3, 2), (5, 2), (8, 3), (8, 8), (7, 4)])
@pytest.mark.parametrize("aggregation", ["variance", "groupwise_correlation"])
def test_streamed_first_block_equals_block_of_full_volume(D, chunk, aggregation):
    features = torch.rand(1, 3, 4, 8, 16, dtype=torch.float64)
    P = _rig(V=3, dtype=torch.float64)
    hypotheses = torch.linspace(1.5, 6.0, D, dtype=torch.float64)[None]
    groups = 2 if aggregation != "variance" else None
    block = ConvNormAct3d(4 if groups is None else 2, 5).double().eval()
    with torch.no_grad():
        block.bn.running_mean.uniform_(-0.5, 0.5)
        block.bn.running_var.uniform_(0.5, 2.0)
        expected = block(cost_volume(features, P, hypotheses, aggregation, groups))
        out = fused_cost_volume_block(features, P, hypotheses, block, aggregation, groups, planes_per_chunk=chunk)
    assert out.is_contiguous(memory_format=torch.channels_last_3d)
    assert torch.allclose(out, expected, atol=1e-12)


def test_only_depth_local_blocks_are_fusable():
    assert can_fuse_first_block(ConvNormAct3d(4, 8).eval())
    assert not can_fuse_first_block(ConvNormAct3d(4, 8).train())  # batch statistics would see a chunk
    assert not can_fuse_first_block(ConvNormAct3d(4, 8, norm_layer=lambda c: torch.nn.GroupNorm(2, c)))
    assert not can_fuse_first_block(ConvNormAct3d(4, 8, stride=2).eval())
    with pytest.raises(RuntimeError, match="autograd off"):
        fused_cost_volume_block(torch.rand(1, 2, 4, 8, 16), _rig(V=2), torch.ones(1, 2), ConvNormAct3d(4, 8).eval())


def test_cost_volume_module_streams_a_declared_block_and_equals_the_whole_volume():
    from mvsblocks.cost import CostVolume

    features = torch.rand(1, 3, 4, 8, 16, dtype=torch.float64)
    P = _rig(V=3, dtype=torch.float64)
    hypotheses = torch.linspace(1.5, 6.0, 7, dtype=torch.float64)[None]
    block = ConvNormAct3d(4, 6).double().eval()
    cv = CostVolume()
    with torch.no_grad():
        assert not cv.can_stream_into(block)  # as built: the plain form builds whole volumes
        set_kernels(cv, "fast")
        assert cv.can_stream_into(block)
        streamed = cv.stream_first_block(features, P, hypotheses, block)
        assert torch.allclose(streamed, block(cv(features, P, hypotheses)), atol=1e-12)
        assert cv(features, P, hypotheses).is_contiguous(memory_format=torch.channels_last_3d)  # the fast layout
    assert not cv.can_stream_into(block)  # autograd on
    assert not cv.can_stream_into(torch.nn.Conv3d(4, 6, 3, padding=1))  # declares nothing


def test_any_object_with_the_declared_members_streams():
    """The contract is the DepthLocalBlock protocol, not the library's class."""

    class PlaneSum(torch.nn.Module):
        out_channels = 4

        def is_depth_local(self):
            return True

        def forward_depth_window(self, window):  # sum of each plane and its two neighbours
            return window[:, :, :-2] + window[:, :, 1:-1] + window[:, :, 2:]

    features = torch.rand(1, 2, 4, 8, 16, dtype=torch.float64)
    P = _rig(V=2, dtype=torch.float64)
    hypotheses = torch.linspace(1.5, 6.0, 5, dtype=torch.float64)[None]
    with torch.no_grad():
        volume = cost_volume(features, P, hypotheses)
        padded = torch.nn.functional.pad(volume, (0, 0, 0, 0, 1, 1))
        expected = padded[:, :, :-2] + padded[:, :, 1:-1] + padded[:, :, 2:]
        out = fused_cost_volume_block(features, P, hypotheses, PlaneSum())
    assert torch.allclose(out, expected, atol=1e-12)
