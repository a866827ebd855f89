"""The one-pass C++ warp + variance against PyTorch's path (``grid_sample`` then the variance) and analytic values."""

import logging

import pytest
import torch

from mvsblocks.cost import cost_volume
from mvsblocks.cost.native import NativeVarianceInputs, native_warp_available, warp_variance_
from mvsblocks.cost.native import build as native_build
from mvsblocks.cost.volume import prepare_cost_volume
from tests.cost.test_cost_volume import _naive_variance, _rig

pytestmark = pytest.mark.skipif(not native_warp_available(), reason="no C++ compiler: the PyTorch path runs")


def _native(features, P, hypotheses):
    prepared = prepare_cost_volume(features, P, native=True)
    assert prepared.native is not None
    B, _, C, H, W = features.shape
    out = torch.full((B, C, hypotheses.shape[1], H, W), float("nan")).contiguous(memory_format=torch.channels_last_3d)
    return warp_variance_(prepared.native, hypotheses, out)


@pytest.mark.parametrize("V", [2, 3, 5])
@pytest.mark.parametrize("C", [1, 3, 8, 17])
@pytest.mark.parametrize("per_pixel", [False, True])
def test_equals_the_textbook_variance_of_grid_sample(V, C, per_pixel):
    torch.manual_seed(V * 100 + C)
    B, H, W, D = 2, 9, 13, 5
    features = torch.rand(B, V, C, H, W)
    P = _rig(B=B, V=V, H=H, W=W)
    hypotheses = torch.linspace(1.0, 8.0, D)[None].repeat(B, 1)
    if per_pixel:
        hypotheses = hypotheses[..., None, None] * (0.8 + 0.4 * torch.rand(B, 1, H, W))
    with torch.no_grad():
        expected = _naive_variance(features.double(), P.double(), hypotheses.double())
        got = _native(features, P, hypotheses)
    assert got.is_contiguous(memory_format=torch.channels_last_3d)
    assert torch.allclose(got.double(), expected, atol=2e-6, rtol=1e-5)


def test_identical_views_have_zero_variance_and_a_far_away_source_leaves_the_reference_alone():
    features = torch.rand(1, 1, 4, 8, 16).expand(1, 3, 4, 8, 16)
    P = _rig(V=1).expand(1, 3, 4, 4)  # the same camera three times
    got = _native(features, P, torch.tensor([[1.0, 3.0, 9.0]]))
    assert got.abs().max().item() < 1e-6
    # a source translated far sideways sees nothing: its samples are zero padding, so
    # Var = (r^2 + 0) / 2 - (r / 2)^2 = r^2 / 4 at every hypothesis
    P = _rig(V=2).clone()
    P[:, 1, 0, 3] += 1e6
    features = torch.rand(1, 2, 3, 8, 16)
    got = _native(features, P, torch.tensor([[1.0, 2.0]]))
    expected = (features[:, 0] ** 2 / 4)[:, :, None].expand_as(got)
    assert torch.allclose(got, expected, atol=1e-7)


def test_points_behind_a_source_sample_padding_and_stay_finite():
    P = _rig(V=2)
    features = torch.rand(1, 2, 3, 8, 16)
    got = _native(features, P, torch.tensor([[-5.0, 0.0, 1e-9, 2.0]]))
    assert torch.isfinite(got).all()
    assert torch.allclose(got[:, :, :3], (features[:, 0] ** 2 / 4)[:, :, None].expand(1, 3, 3, 8, 16), atol=1e-7)


def test_writes_a_depth_window_of_a_larger_volume_and_nothing_else():
    features, P = torch.rand(1, 3, 5, 8, 16), _rig(V=3)
    hypotheses = torch.tensor([[1.0, 2.0, 3.0, 4.0]])
    window = torch.full((1, 5, 7, 8, 16), -1.0).contiguous(memory_format=torch.channels_last_3d)
    prepared = prepare_cost_volume(features, P, native=True)
    warp_variance_(prepared.native, hypotheses[:, 1:3], window[:, :, 2:4])
    with torch.no_grad():
        expected = cost_volume(features, P, hypotheses)
    assert torch.allclose(window[:, :, 2:4], expected[:, :, 1:3], atol=1e-6)
    assert (window[:, :, :2] == -1).all() and (window[:, :, 4:] == -1).all()


def test_the_fast_cost_volume_equals_the_pytorch_path_also_for_half_features():
    from mvsblocks.cost import CostVolume
    from mvsblocks.nn import set_kernels

    features, P = torch.rand(1, 3, 4, 8, 16).half(), _rig(V=3)
    hypotheses = torch.linspace(1.0, 5.0, 6)[None]
    with torch.no_grad():
        expected = cost_volume(features, P, hypotheses)
        got = set_kernels(CostVolume(), "fast")(features, P, hypotheses)
    assert got.dtype == torch.float32 and got.is_contiguous(memory_format=torch.channels_last_3d)
    assert torch.allclose(got, expected, atol=1e-6)


@pytest.mark.parametrize(
    "out, match",
    [
        (torch.empty(1, 3, 2, 8, 16), "channels-last planes"),  # contiguous: channels are not innermost
        (torch.empty(1, 3, 2, 8, 16, dtype=torch.float64).contiguous(memory_format=torch.channels_last_3d), "float32"),
        (torch.empty(1, 3, 3, 8, 16).contiguous(memory_format=torch.channels_last_3d), r"\(1, 3, 2, 8, 16\)"),
    ],
)
def test_a_bad_out_is_refused_naming_it(out, match):
    prepared = prepare_cost_volume(torch.rand(1, 2, 3, 8, 16), _rig(V=2), native=True)
    with pytest.raises(ValueError, match=f"`out`.*{match}|{match}.*`out`|`out`"):
        warp_variance_(prepared.native, torch.tensor([[1.0, 2.0]]), out)


def test_turned_off_by_the_environment_the_pytorch_path_runs(monkeypatch):
    monkeypatch.setenv("MVSBLOCKS_NATIVE_KERNELS", "0")
    assert not native_warp_available()
    features, P = torch.rand(1, 3, 4, 8, 16), _rig(V=3)
    assert prepare_cost_volume(features, P, native=True).native is None
    with pytest.raises(RuntimeError, match="unavailable"):
        warp_variance_(NativeVarianceInputs.prepare(features, prepare_cost_volume(features, P).maps),
                       torch.ones(1, 2), torch.empty(1, 4, 2, 8, 16))  # fmt: skip


def test_a_failing_compiler_is_logged_once_and_gives_no_library(tmp_path, monkeypatch, caplog):
    source = tmp_path / "broken_kernel.cpp"
    source.write_text('extern "C" int f() { return 0; }\n')
    monkeypatch.setenv("MVSBLOCKS_KERNEL_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CXX", "false")  # a "compiler" that always fails
    with caplog.at_level(logging.WARNING, logger=native_build.__name__):
        assert native_build.load_kernel_library(source) is None
        assert native_build.load_kernel_library(source) is None
    assert len([r for r in caplog.records if "broken_kernel.cpp is unavailable" in r.getMessage()]) == 1
    assert not any((tmp_path / "cache").glob("*.so"))  # no partial build left behind


def test_a_built_library_is_cached_by_source_and_reused(tmp_path, monkeypatch):
    source = tmp_path / "answer.cpp"
    source.write_text('extern "C" int answer() { return 42; }\n')
    monkeypatch.setenv("MVSBLOCKS_KERNEL_CACHE", str(tmp_path / "cache"))
    library = native_build.load_kernel_library(source)
    assert library is not None and library.answer() == 42
    built = list((tmp_path / "cache").glob("answer-*.so"))
    assert len(built) == 1 and not list((tmp_path / "cache").glob(".answer-*"))


def test_run_split_covers_every_item_once():
    seen = []
    native_build.run_split(lambda begin, end: seen.extend(range(begin, end)), 1001, min_per_thread=3)
    assert sorted(seen) == list(range(1001))


def test_after_a_fork_the_pool_is_started_afresh():
    """A forked child has none of the parent's worker threads; the at-fork hook makes run_split start new ones."""
    native_build.run_split(lambda begin, end: None, 100)
    native_build._forget_pool()  # what the child runs at fork
    seen = []
    native_build.run_split(lambda begin, end: seen.extend(range(begin, end)), 100)
    assert sorted(seen) == list(range(100))


@pytest.mark.parametrize("V", [2, 3, 5])
@pytest.mark.parametrize("per_pixel", [False, True])
def test_the_view_weighted_variance_equals_the_pytorch_aggregation(V, per_pixel):
    """Against ``view_weighted_variance_aggregation`` of ``grid_sample``'s samples, with sources that leave
    the image (the wide rig) so that the seen counts vary from 0 to V - 1 across the volume."""
    torch.manual_seed(V)
    B, C, H, W, D = 2, 6, 9, 13, 5
    features = torch.rand(B, V, C, H, W)
    P = _rig(B=B, V=V, H=H, W=W)
    P[:, 1:, 0, 3] += torch.linspace(-40.0, 40.0, V - 1)  # sideways: parts of every source fall outside
    hypotheses = torch.linspace(1.0, 8.0, D)[None].repeat(B, 1)
    if per_pixel:
        hypotheses = hypotheses[..., None, None] * (0.8 + 0.4 * torch.rand(B, 1, H, W))
    with torch.no_grad():
        expected = cost_volume(features.double(), P.double(), hypotheses.double(), "view_weighted_variance")
        prepared = prepare_cost_volume(features, P, "view_weighted_variance", native=True)
        out = torch.full((B, C, D, H, W), float("nan")).contiguous(memory_format=torch.channels_last_3d)
        got = warp_variance_(prepared.native, hypotheses, out, aggregation="view_weighted_variance")
        fast = cost_volume(features, P, hypotheses, "view_weighted_variance", native=True,
                           memory_format=torch.channels_last_3d)  # fmt: skip
    assert torch.allclose(got.double(), expected, atol=2e-6, rtol=1e-5)
    assert torch.equal(fast, got)


def test_an_unknown_aggregation_is_refused_naming_it():
    prepared = prepare_cost_volume(torch.rand(1, 2, 3, 8, 16), _rig(V=2), native=True)
    out = torch.empty(1, 3, 2, 8, 16).contiguous(memory_format=torch.channels_last_3d)
    with pytest.raises(ValueError, match="`aggregation`"):
        warp_variance_(prepared.native, torch.ones(1, 2), out, aggregation="groupwise_correlation")


@pytest.mark.parametrize(
    "hypotheses",
    [torch.ones(1, 2), torch.ones(2, 2, 8, 15), torch.ones(2, 2, 7, 16), torch.ones(2, 0), torch.ones(2, 2, 1)],
)
def test_hypotheses_of_the_wrong_shape_are_refused_naming_them(hypotheses):
    prepared = prepare_cost_volume(torch.rand(2, 2, 3, 8, 16), _rig(B=2, V=2), native=True)
    out = torch.empty(2, 3, hypotheses.shape[1], 8, 16).contiguous(memory_format=torch.channels_last_3d)
    with pytest.raises(ValueError, match="`hypotheses`"):
        warp_variance_(prepared.native, hypotheses, out)
