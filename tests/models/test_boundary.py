"""DDRNet.forward validates its cameras, depth range and sizes once, for both camera call forms."""

import pytest
import torch

import mvsblocks.cost.volume as volume_module
import mvsblocks.models.ddrnet as ddrnet_module
from mvsblocks.geometry import Cameras, cameras_to_casmvsnet
from mvsblocks.models import DDRNet, DDRNetConfig
from tests.models._toy import toy_inputs


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    return DDRNet(DDRNetConfig(num_hypotheses=(16, 8, 8))).eval()


def _broken(cams: Cameras, what: str) -> Cameras:
    K, E = cams.intrinsics.clone(), cams.extrinsics.clone()
    if what == "fx":
        K[0, 2, 0, 0] = -80.0
    elif what == "nan_K":
        K[0, 1, 1, 2] = float("nan")
    elif what == "K_row":
        K[0, 1, 2] = torch.tensor([0.0, 0.5, 1.0])
    elif what == "singular_E":
        E[0, 1, :3, :3] = 0.0
    elif what == "E_row":
        E[0, 2, 3, 3] = 2.0
    return Cameras.unchecked(K, E)  # build it past Cameras' own checks: the model must still refuse it


CASES = {
    "fx": ("intrinsics", "positive focal lengths"),
    "nan_K": ("intrinsics", "must be finite"),
    "K_row": ("intrinsics", r"last row \[0, 0, 1\]"),
    "singular_E": ("extrinsics", "must be invertible"),
    "E_row": ("extrinsics", r"last row \[0, 0, 0, 1\]"),
}


@pytest.mark.parametrize("what", CASES)
def test_bad_cameras_are_refused_in_both_call_forms(model, what):
    imgs, cams, dv = toy_inputs(H=32, W=32)
    bad = _broken(cams, what)
    part, message = CASES[what]
    with torch.no_grad():
        with pytest.raises(ValueError, match=f"`cameras.{part}` .*{message}"):
            model(imgs, bad, dv)
        layout = cameras_to_casmvsnet(bad)
        with pytest.raises(ValueError, match=rf"`proj_matrices\['stage1'\]\[.*\({part}\)` .*{message}"):
            model(imgs, layout, dv)


@pytest.mark.parametrize(
    "depth_values, message",
    [
        (torch.tensor([[425.0, float("nan"), 935.0]]), "`depth_values` must be finite"),
        (torch.tensor([[-1.0, 400.0, 935.0]]), "`depth_values` must be strictly positive"),
        (torch.tensor([[935.0, 700.0, 425.0]]), "`depth_values` must be strictly increasing"),
        (torch.tensor([[425.0]]), "D0 >= 2"),
    ],
)
def test_bad_depth_values(model, depth_values, message):
    imgs, cams, _ = toy_inputs(H=32, W=32)
    with torch.no_grad(), pytest.raises(ValueError, match=message):
        model(imgs, cams, depth_values)


def test_empty_and_too_small_inputs(model):
    imgs, cams, dv = toy_inputs(H=32, W=32)
    with torch.no_grad():
        with pytest.raises(ValueError, match="`imgs` is empty: B=0"):
            model(imgs[:0], cams, dv[:0])
        with pytest.raises(ValueError, match="`imgs` is empty: V=0"):
            model(imgs[:, :0], cams, dv)
        with pytest.raises(ValueError, match="`imgs` is empty: H=0"):
            model(imgs[..., :0, :], cams, dv)
        with pytest.raises(ValueError, match=r"multiples of 32 .*\(H, W\)=\(1, 1\)"):
            model(imgs[..., :1, :1], cams, dv)
        with pytest.raises(ValueError, match="`intrinsics` is empty: B=0"):
            Cameras(cams.intrinsics[:0], cams.extrinsics[:0])


def test_casmvsnet_layout_errors_name_the_adapter(model):
    imgs, cams, dv = toy_inputs(H=32, W=32)
    layout = cameras_to_casmvsnet(cams)
    layout["stage2"] = cams.scaled(0.5).projection_matrices()  # (B, V, 4, 4) where the layout is expected
    with torch.no_grad(), pytest.raises(ValueError, match=r"proj_matrices\['stage2'\].*cameras_to_casmvsnet"):
        model(imgs, layout, dv)


def test_one_value_check_per_forward(model, monkeypatch):
    calls = {"model": 0, "cost": 0}
    check = ddrnet_module.check_rules

    def counting(rules):
        calls["model"] += 1
        return check(rules)

    def cost_rules(rules):
        calls["cost"] += len(rules)  # the stages' cost volumes run no value rule of their own

    monkeypatch.setattr(ddrnet_module, "check_rules", counting)
    monkeypatch.setattr(volume_module, "check_rules", cost_rules)
    imgs, cams, dv = toy_inputs(H=32, W=32)
    with torch.no_grad():
        model(imgs, cams, dv)
        model(imgs, cameras_to_casmvsnet(cams), dv)
    assert calls == {"model": 2, "cost": 0}


def test_valid_inputs_give_the_same_depth_in_both_forms(model):
    imgs, cams, dv = toy_inputs(H=32, W=32)
    with torch.no_grad():
        a = model(imgs, cams, dv).depth
        b = model(imgs, cameras_to_casmvsnet(cams), dv).depth
    assert torch.isfinite(a).all() and torch.allclose(a, b, atol=1e-4)
