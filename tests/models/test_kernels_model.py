"""The fast kernels (streamed cost volume, oneDNN, channels-last, folded BN) equal the plain modules."""

import pytest
import torch

from mvsblocks.cost import CostVolume
from mvsblocks.models import DDRNet, DDRNetConfig
from mvsblocks.nn import set_kernels
from mvsblocks.nn.kernels import OneDnnConv2d, OneDnnConv3d
from tests.models._toy import toy_inputs

_KERNELS = ("_convolution_pointwise", "_convolution_transpose_pointwise")


def _randomise_bn(model):
    with torch.no_grad():  # non-trivial BN statistics, so folding is exercised
        for m in model.modules():
            if isinstance(m, torch.nn.modules.batchnorm._BatchNorm):
                m.running_mean.uniform_(-0.1, 0.1)
                m.running_var.uniform_(0.8, 1.2)


def _record(monkeypatch) -> tuple[list[str], list[int]]:
    """Record every direct oneDNN convolution call and every streamed cost volume."""
    calls: list[str] = []
    for name in _KERNELS:
        kernel = getattr(torch.ops.mkldnn, name)
        monkeypatch.setattr(
            torch.ops.mkldnn, name, lambda *a, _k=kernel, _n=name, **kw: calls.append(_n) or _k(*a, **kw)
        )
    streamed: list[int] = []
    original = CostVolume.stream_first_block
    monkeypatch.setattr(CostVolume, "stream_first_block", lambda *a, **k: streamed.append(1) or original(*a, **k))
    return calls, streamed


@pytest.mark.parametrize("sampler", ["learned", "fixed"])
def test_fast_inference_equals_plain(monkeypatch, sampler):
    torch.manual_seed(0)
    model = DDRNet(DDRNetConfig(sampler=sampler)).eval()
    _randomise_bn(model)
    imgs, cams, dv = toy_inputs(V=3, H=64, W=96)
    with torch.inference_mode():
        plain = model.set_kernels("plain")(imgs, cams, dv)
    calls, streamed = _record(monkeypatch)
    with torch.inference_mode():
        fast = model.set_kernels("fast")(imgs, cams, dv)
    assert len(streamed) == 3 and set(calls) == set(_KERNELS)  # every size takes the fast path
    for a, b in zip(fast.stages, plain.stages):
        assert torch.allclose(a.hypotheses, b.hypotheses, rtol=1e-5)
        assert ((a.depth - b.depth).abs().max() / b.depth.abs().max()) < 1e-5
        assert (a.probability - b.probability).abs().max() < 1e-4


def test_plain_uses_no_onednn_call_and_no_streaming(monkeypatch):
    model = DDRNet(DDRNetConfig(num_hypotheses=(16, 8, 8))).eval().set_kernels("plain")
    calls, streamed = _record(monkeypatch)
    imgs, cams, dv = toy_inputs(V=2, H=32, W=32)
    with torch.inference_mode():
        out = model(imgs, cams, dv)
    assert torch.isfinite(out.depth).all()
    assert calls == [] and streamed == []
    model.set_kernels("fast")
    with torch.inference_mode():
        model(imgs, cams, dv)
    assert len(streamed) == 3 and set(calls) == set(_KERNELS)


def test_a_new_model_is_fast_and_the_conversion_keeps_the_state_dict():
    model = DDRNet(DDRNetConfig(num_hypotheses=(16, 8, 8)))
    assert model.kernels == "fast" and type(model.feature.out1) is OneDnnConv2d
    assert type(model.stages[0].regularizer.conv0.conv) is OneDnnConv3d
    assert model.stages[0].cost_volume.kernels == "fast" and model.stages[0].regularizer.kernels == "fast"
    state = model.state_dict()
    params = [id(p) for p in model.parameters()]
    model.set_kernels("plain")
    assert type(model.feature.out1) is torch.nn.Conv2d and model.stages[0].regularizer.kernels == "plain"
    assert [id(p) for p in model.parameters()] == params
    assert list(model.state_dict()) == list(state)
    assert all(torch.equal(v, state[k]) for k, v in model.state_dict().items())
    assert set_kernels(model, "fast") is model


def test_training_never_streams_but_uses_onednn(monkeypatch):
    model = DDRNet(DDRNetConfig(num_hypotheses=(16, 8, 8))).train()
    monkeypatch.setattr(CostVolume, "stream_first_block", lambda *a, **k: pytest.fail("streamed under grad"))
    calls, _ = _record(monkeypatch)
    imgs, cams, dv = toy_inputs(V=2, H=32, W=32)
    out = model(imgs, cams, dv)
    sum(s.depth.mean() for s in out.stages).backward()
    assert set(calls) == set(_KERNELS)
    assert all(p.grad is not None for p in model.feature.parameters())


def test_set_kernels_rejects_unknown_modes():
    model = DDRNet(DDRNetConfig(num_hypotheses=(16, 8, 8)))
    with pytest.raises(ValueError, match="mode"):
        model.set_kernels("turbo")
    with pytest.raises(ValueError, match="mode"):
        model.set_kernels(None)
