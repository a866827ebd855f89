"""The one validation module: typed errors that name the argument, and the switch of the value checks.

Oracles: the expected shapes, names and types are written out here; "the checks are skipped" is
observed by recording every torch function a call runs (a value check needs ``isfinite``/``inv_ex``).
"""

import pickle

import pytest
import torch
from torch.overrides import TorchFunctionMode

from mvsblocks.geometry import Cameras, homography_warp, projection_matrices
from mvsblocks.validation import (
    ChoiceError,
    DataFormatError,
    DeviceError,
    DTypeError,
    InputError,
    RangeError,
    ShapeError,
    check_choice,
    check_finite,
    check_increasing,
    check_invertible,
    check_like,
    check_positive,
    check_positive_int,
    check_shape,
    checks,
    checks_enabled,
    set_checks,
)


def _cameras(V=2):
    K = torch.tensor([[20.0, 0, 7.5], [0, 20, 5.5], [0, 0, 1]]).expand(1, V, 3, 3).clone()
    E = torch.eye(4).repeat(1, V, 1, 1)
    E[0, 1:, 0, 3] = -0.2
    return K, E


class _Recorder(TorchFunctionMode):
    def __init__(self):
        super().__init__()
        self.names = []

    def __torch_function__(self, func, types, args=(), kwargs=None):
        self.names.append(getattr(func, "__name__", str(func)))
        return func(*args, **(kwargs or {}))


def test_the_errors_subclass_the_builtin_errors():
    for error, base in [(ShapeError, ValueError), (RangeError, ValueError), (ChoiceError, ValueError),
                        (DeviceError, ValueError), (DataFormatError, ValueError), (DTypeError, TypeError)]:  # fmt: skip
        assert issubclass(error, base) and issubclass(error, InputError)
    assert not issubclass(DTypeError, ValueError)


def test_a_shape_error_names_the_argument_and_the_expected_shape():
    check_shape(torch.zeros(2, 3), "depth_hypotheses", ["B", "D", "H", "W"], ["B", "D"])  # matches (B, D)
    with pytest.raises(ShapeError, match=r"`depth` must have shape \(B, H, W\), got \(2, 3\)") as caught:
        check_shape(torch.zeros(2, 3), "depth", ["B", "H", "W"])
    assert (caught.value.argument, caught.value.expected, caught.value.got) == ("depth", "(B, H, W)", (2, 3))
    K, E = _cameras()
    with pytest.raises(ShapeError) as caught:
        Cameras(K[0], E)
    assert caught.value.argument == "intrinsics" and caught.value.expected == "(B, V, 3, 3)"
    assert caught.value.got == (2, 3, 3)


def test_the_other_typed_errors_name_their_argument():
    K, E = _cameras()
    with pytest.raises(DTypeError) as caught:
        Cameras(K.double(), E)
    assert caught.value.argument == "extrinsics" and isinstance(caught.value, TypeError)
    with pytest.raises(DeviceError) as caught:
        check_like(torch.eye(3, device="meta"), "intrinsics", torch.eye(3), "extrinsics")
    assert caught.value.argument == "intrinsics" and caught.value.got == torch.device("meta")
    with pytest.raises(ChoiceError) as caught:
        check_choice("median", "aggregation", ("variance", "gwc"))
    assert caught.value.expected == ("variance", "gwc") and caught.value.got == "median"
    with pytest.raises(RangeError) as caught:
        check_positive_int(0, "num_views", 2)
    assert caught.value.argument == "num_views"
    bad = K.clone()
    bad[0, 1, 1, 1] = -20.0
    with pytest.raises(RangeError, match=r"`intrinsics` must have positive focal lengths.*\(0, 1\)") as caught:
        Cameras(bad, E)
    assert caught.value.argument == "intrinsics" and caught.value.got == (0, 1)


def test_the_errors_survive_pickling_with_their_fields():
    error = ShapeError("`x` must have shape (B, H, W), got (2,)", argument="x", expected="(B, H, W)", got=(2,))
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is ShapeError and str(back) == str(error)
    assert (back.argument, back.expected, back.got) == ("x", "(B, H, W)", (2,))
    data = pickle.loads(pickle.dumps(DataFormatError("pair.txt", "expected an integer", line=3)))
    assert (str(data), data.line, data.reason) == ("pair.txt: line 3: expected an integer", 3, "expected an integer")


def test_the_switch_skips_the_value_checks_and_keeps_the_shape_checks():
    nan = torch.tensor([1.0, float("nan")])
    with pytest.raises(RangeError):
        check_finite(nan, "depth")
    with checks(False):
        assert not checks_enabled()
        check_finite(nan, "depth")
        check_positive(torch.tensor([-1.0]), "scale")
        check_increasing(torch.tensor([3.0, 1.0]), "depth_values")
        torch.testing.assert_close(check_invertible(2 * torch.eye(3), "K"), 0.5 * torch.eye(3))
        K, E = _cameras()
        K[0, 0, 0, 0] = float("nan")
        assert torch.isnan(Cameras(K, E).intrinsics).any()  # built, not refused
        with pytest.raises(ShapeError):
            check_shape(torch.zeros(3), "depth", ["B", "H", "W"])
        with pytest.raises(DTypeError):
            Cameras(K.int(), E)
        with pytest.raises(ChoiceError):
            check_choice("x", "mode", ("a",))
    assert checks_enabled()


def test_the_switch_really_runs_no_value_check():
    """With the checks off, building cameras runs no torch op that reads values (no isfinite, no inverse)."""
    K, E = _cameras()
    with _Recorder() as on:
        Cameras(K, E)
        projection_matrices(K, E)
    value_ops = {"isfinite", "linalg_inv_ex", "inv_ex", "any", "all", "amax", "tolist"}
    assert {"isfinite", "any"} <= set(on.names) and {"linalg_inv_ex", "inv_ex"} & set(on.names)
    with checks(False), _Recorder() as off:
        Cameras(K, E)
        projection_matrices(K, E)
    assert not value_ops & set(off.names), off.names


def test_the_warp_respects_the_switch():
    K, E = _cameras()
    proj = projection_matrices(K, E)
    features = torch.rand(1, 2, 6, 8)
    hypotheses = torch.tensor([[-1.0, 2.0]])  # a negative depth: refused with the checks on
    with pytest.raises(RangeError, match="depth_hypotheses"):
        homography_warp(features, proj[:, 1], proj[:, 0], hypotheses)
    with checks(False):
        assert homography_warp(features, proj[:, 1], proj[:, 0], hypotheses).shape == (1, 2, 2, 6, 8)


def test_set_checks_is_global_restored_by_the_context_and_refuses_non_bools():
    try:
        set_checks(False)
        assert not checks_enabled()
        with checks(True):
            assert checks_enabled()
        assert not checks_enabled()
    finally:
        set_checks(True)
    with pytest.raises(RuntimeError), checks(False):
        raise RuntimeError("inside")
    assert checks_enabled()
    with pytest.raises(DTypeError, match="`enabled` must be a bool"):
        set_checks(0)


def test_the_transitional_paths_are_gone():
    import importlib.util

    assert importlib.util.find_spec("mvsblocks._checks") is None
    assert importlib.util.find_spec("mvsblocks.geometry.validation") is None
