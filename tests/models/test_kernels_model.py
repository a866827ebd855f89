"""The lean inference path (streamed cost volume, oneDNN, channels-last, folded BN) equals the plain one."""

import pytest
import torch

import mvsblocks.models.ddrnet as ddrnet_module
import mvsblocks.models.stage as stage_module
import mvsblocks.nn.onednn as onednn
from mvsblocks.cost import CostVolume
from mvsblocks.models import DDRNet, DDRNetConfig
from tests.models._toy import toy_inputs


def _set_threshold(monkeypatch, value):
    for module in (onednn, stage_module, ddrnet_module):
        monkeypatch.setattr(module, "MIN_ELEMENTS", value)


@pytest.mark.parametrize("sampler", ["learned", "fixed"])
def test_lean_equals_plain(monkeypatch, sampler):
    torch.manual_seed(0)
    model = DDRNet(DDRNetConfig(sampler=sampler)).eval()
    with torch.no_grad():  # non-trivial BN statistics, so folding is exercised
        for m in model.modules():
            if isinstance(m, torch.nn.modules.batchnorm._BatchNorm):
                m.running_mean.uniform_(-0.1, 0.1)
                m.running_var.uniform_(0.8, 1.2)
    imgs, cams, dv = toy_inputs(V=3, H=64, W=96)
    _set_threshold(monkeypatch, 1 << 60)
    with torch.inference_mode():
        plain = model(imgs, cams, dv)
    _set_threshold(monkeypatch, 0)  # everything takes the lean path
    calls = []
    original = CostVolume.stream_first_block
    monkeypatch.setattr(CostVolume, "stream_first_block", lambda *a, **k: calls.append(1) or original(*a, **k))
    with torch.inference_mode():
        lean = model(imgs, cams, dv)
    assert len(calls) == 3
    for a, b in zip(lean.stages, plain.stages):
        assert torch.allclose(a.hypotheses, b.hypotheses, rtol=1e-5)
        assert ((a.depth - b.depth).abs().max() / b.depth.abs().max()) < 1e-5
        assert (a.probability - b.probability).abs().max() < 1e-4


def test_training_mode_never_takes_the_lean_path(monkeypatch):
    model = DDRNet(DDRNetConfig(num_hypotheses=(16, 8, 8))).train()
    _set_threshold(monkeypatch, 0)
    monkeypatch.setattr(CostVolume, "stream_first_block", lambda *a, **k: pytest.fail("lean path under grad"))
    imgs, cams, dv = toy_inputs(V=2, H=32, W=32)
    out = model(imgs, cams, dv)
    sum(s.depth.mean() for s in out.stages).backward()
    assert all(p.grad is not None for p in model.feature.parameters())


def _record_onednn_convolutions(monkeypatch) -> list[str]:
    """Record every call of the oneDNN convolution kernels that :func:`onednn.conv_forward` dispatches to."""
    calls = []
    for name in ("_convolution_pointwise", "_convolution_transpose_pointwise"):
        kernel = getattr(torch.ops.mkldnn, name)
        monkeypatch.setattr(
            torch.ops.mkldnn, name, lambda *a, _k=kernel, _n=name, **kw: calls.append(_n) or _k(*a, **kw)
        )
    return calls


def test_set_lean_inference_off_keeps_the_plain_path(monkeypatch):
    model = DDRNet(DDRNetConfig(num_hypotheses=(16, 8, 8))).eval().set_lean_inference(False)
    assert not model.lean_inference
    _set_threshold(monkeypatch, 0)  # every convolution is large enough for oneDNN
    streamed = []
    original = CostVolume.stream_first_block
    monkeypatch.setattr(CostVolume, "stream_first_block", lambda *a, **k: streamed.append(1) or original(*a, **k))
    used = _record_onednn_convolutions(monkeypatch)
    imgs, cams, dv = toy_inputs(V=2, H=32, W=32)
    with torch.inference_mode():
        out = model(imgs, cams, dv)
    assert torch.isfinite(out.depth).all()
    assert used == [] and streamed == []  # off: no convolution goes to oneDNN, no volume is streamed
    assert model.set_lean_inference(True).lean_inference
    with torch.inference_mode():  # the recorders see the lean path when it is on
        lean = model(imgs, cams, dv)
    assert len(streamed) == 3 and "_convolution_pointwise" in used and "_convolution_transpose_pointwise" in used
    assert ((lean.depth - out.depth).abs().max() / out.depth.abs().max()) < 1e-5
