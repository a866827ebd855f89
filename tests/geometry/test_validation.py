"""Every public geometry entry point refuses the same bad cameras, hypotheses and sizes with the same message.

The oracle for "bad" is written out by hand here: a camera with a non-finite entry, a non-positive focal
length, a wrong last row or a singular matrix; hypotheses that are not finite and positive.
"""

import pytest
import torch

from mvsblocks.cost import CostVolume, cost_volume
from mvsblocks.geometry import (
    Cameras,
    cameras_from_casmvsnet,
    cameras_to_casmvsnet,
    casmvsnet_projection_matrices,
    depth_to_points,
    homography_warp,
    homography_warp_with_mask,
    project_points,
    projection_matrices,
    relative_pose,
)
from tests._helpers import intrinsics, proj, translation


def _K(V=2):
    return intrinsics(20.0, 7.5, 3.5).float().expand(1, V, 3, 3).clone()


def _E(V=2):
    return torch.stack([translation(-0.2 * v).float() for v in range(V)])[None].clone()


def _bad_K(case):
    K = _K()
    if case == "nan":
        K[0, 1, 0, 2] = float("nan")
    elif case == "fx":
        K[0, 1, 0, 0] = -20.0
    elif case == "fy":
        K[0, 1, 1, 1] = 0.0
    elif case == "row":
        K[0, 1, 2, 2] = 2.0
    return K


def _bad_E(case):
    E = _E()
    if case == "inf":
        E[0, 1, 1, 3] = float("inf")
    elif case == "singular":
        E[0, 1, :3, :3] = 0.0
    elif case == "row":
        E[0, 1, 3, 0] = 1.0
    return E


K_CASES = {
    "nan": "must be finite",
    "fx": "positive focal lengths",
    "fy": "positive focal lengths",
    "row": r"\[0, 0, 1\]",
}
E_CASES = {"inf": "must be finite", "singular": "must be invertible", "row": r"\[0, 0, 0, 1\]"}


@pytest.mark.parametrize("case", K_CASES)
def test_bad_intrinsics_are_refused_everywhere(case):
    K, E = _bad_K(case), _E()
    match = f"`intrinsics` .*{K_CASES[case]}.*index \\(0, 1\\)"
    with pytest.raises(ValueError, match=match):
        Cameras(K, E)
    with pytest.raises(ValueError, match=match):
        projection_matrices(K, E)
    with pytest.raises(ValueError, match=f"`intrinsics` .*{K_CASES[case]}"):
        depth_to_points(torch.ones(1, 4, 8), K[:, 1], E[:, 1])
    with pytest.raises(ValueError, match=f"`intrinsics` .*{K_CASES[case]}"):
        project_points(torch.ones(1, 5, 3), K[:, 1], E[:, 1])
    layout = torch.zeros(1, 2, 2, 4, 4)
    layout[:, :, 0], layout[:, :, 1, :3, :3], layout[:, :, 1, 3, 3] = E, K, 1.0
    for fn in (casmvsnet_projection_matrices, cameras_from_casmvsnet):
        with pytest.raises(ValueError, match=rf"proj_matrices\[\.\.\., 1, :3, :3\] \(intrinsics\)` .*{K_CASES[case]}"):
            fn(layout)


@pytest.mark.parametrize("case", E_CASES)
def test_bad_extrinsics_are_refused_everywhere(case):
    K, E = _K(), _bad_E(case)
    with pytest.raises(ValueError, match=f"`extrinsics` .*{E_CASES[case]}.*index \\(0, 1\\)"):
        Cameras(K, E)
    with pytest.raises(ValueError, match=f"`extrinsics` .*{E_CASES[case]}"):
        projection_matrices(K, E)
    with pytest.raises(ValueError, match=f"`src_extrinsics` .*{E_CASES[case]}"):
        relative_pose(E[:, 0], E[:, 1])
    layout = torch.zeros(1, 2, 2, 4, 4)
    layout[:, :, 0], layout[:, :, 1, :3, :3], layout[:, :, 1, 3, 3] = E, K, 1.0
    with pytest.raises(ValueError, match=rf"\[\.\.\., 0, :, :\] \(extrinsics\)` .*{E_CASES[case]}"):
        cameras_from_casmvsnet(layout)


def test_valid_cameras_pass_and_internal_forms_are_unchecked():
    cams = Cameras(_K(), _E())
    assert cams.scaled(0.5).intrinsics[0, 0, 0, 0] == 10.0
    trusted = Cameras.unchecked(_bad_K("fx"), _E())  # the caller validated (or chose not to)
    assert trusted.intrinsics[0, 1, 0, 0] == -20.0
    with pytest.raises(ValueError, match="`intrinsics` is empty: B=0"):
        Cameras(_K()[:0], _E()[:0])
    with pytest.raises(ValueError, match="`intrinsics` is empty: V=0"):
        cams.select_views([])
    with pytest.raises(ValueError, match="`scale` must be positive"):
        cams.scaled(float("nan"))


def _warp_args(**changes):
    P = proj(intrinsics(20.0, 7.5, 3.5), translation()).float()
    args = {
        "src_features": torch.rand(1, 4, 8, 16),
        "src_proj": P[None],
        "ref_proj": P[None],
        "depth_hypotheses": torch.ones(1, 2),
    }
    args.update(changes)
    return args


def _cost_args(warp):
    """The cost-volume call with the same features/cameras/hypotheses as the warp call."""
    features = torch.stack([warp["src_features"], warp["src_features"]], dim=1)
    return {
        "features": features,
        "proj": torch.stack([warp["ref_proj"], warp["src_proj"]], dim=1),
        "hypotheses": warp["depth_hypotheses"],
    }


P_OK = proj(intrinsics(20.0, 7.5, 3.5), translation()).float()[None]
P_NAN, P_ROW = P_OK.clone(), P_OK.clone()
P_NAN[0, 0, 0] = float("nan")
P_ROW[0, 3, 2] = 0.5
SHARED = [
    ({"src_features": torch.rand(1, 4, 1, 16)}, "at least 2x2 pixels"),
    ({"src_features": torch.rand(1, 4, 8, 1)}, "at least 2x2 pixels"),
    (
        {
            "src_features": torch.rand(0, 4, 8, 16),
            "src_proj": P_OK[:0],
            "ref_proj": P_OK[:0],
            "depth_hypotheses": torch.ones(0, 2),
        },
        "empty: B=0",
    ),
    ({"src_features": torch.rand(1, 0, 8, 16)}, "empty: C=0"),
    ({"depth_hypotheses": torch.ones(1, 0)}, "empty: D=0"),
    ({"depth_hypotheses": torch.tensor([[1.0, float("nan")]])}, "must be finite"),
    ({"depth_hypotheses": torch.tensor([[1.0, 0.0]])}, "must be strictly positive"),
    ({"src_proj": P_NAN}, "must be finite"),
    ({"ref_proj": P_NAN}, "must be finite"),
    ({"src_proj": torch.zeros(1, 4, 4)}, "must be invertible"),
    ({"ref_proj": P_ROW}, r"last row \[0, 0, 0, 1\]"),
]


@pytest.mark.parametrize("changes, match", SHARED)
def test_warp_and_cost_volume_refuse_the_same_inputs(changes, match):
    warp = _warp_args(**changes)
    with pytest.raises(ValueError, match=match):
        homography_warp(**warp)
    with pytest.raises(ValueError, match=match):
        homography_warp_with_mask(**warp)
    with pytest.raises(ValueError, match=match):
        cost_volume(**_cost_args(warp))
    with pytest.raises(ValueError, match=match):
        CostVolume()(**_cost_args(warp))


def test_two_pixel_inputs_are_accepted_by_both():
    warp = _warp_args(src_features=torch.rand(1, 4, 2, 2))
    assert torch.isfinite(homography_warp(**warp)).all()
    assert torch.isfinite(cost_volume(**_cost_args(warp))).all()


def test_casmvsnet_stage_tensor_errors_name_the_adapter():
    layout = cameras_to_casmvsnet(Cameras(_K(), _E()))["stage1"]  # (1, 2, 2, 4, 4)
    with pytest.raises(ValueError, match="casmvsnet_projection_matrices.*cameras_from_casmvsnet"):
        cost_volume(torch.rand(1, 2, 4, 8, 16), layout, torch.ones(1, 2))
    with pytest.raises(ValueError, match="casmvsnet_projection_matrices"):
        homography_warp(**_warp_args(src_proj=layout[:, 1]))  # (B, 2, 4, 4) for (B, 4, 4)
    with pytest.raises(ValueError, match="cameras_from_casmvsnet"):
        Cameras(layout[:, :, 1, :3, :3], layout)
    with pytest.raises(ValueError, match="pass one view"):
        homography_warp(**_warp_args(src_proj=casmvsnet_projection_matrices(layout)))
    with pytest.raises(ValueError, match="cameras_to_casmvsnet"):
        cameras_from_casmvsnet(casmvsnet_projection_matrices(layout))  # (B, V, 4, 4) for the layout


def test_moving_cameras_does_not_validate_again_but_a_cast_does(monkeypatch):
    import mvsblocks.geometry.cameras as cameras_module
    from mvsblocks.geometry import Cameras

    K = torch.tensor([[50.0, 0, 15.5], [0, 50, 11.5], [0, 0, 1]]).expand(1, 2, 3, 3)
    cams = Cameras(K, torch.eye(4).repeat(1, 2, 1, 1))
    calls = []
    original = cameras_module._check_cameras
    monkeypatch.setattr(cameras_module, "_check_cameras", lambda *a: calls.append(1) or original(*a))
    moved = cams.to("cpu")
    assert torch.equal(moved.intrinsics, cams.intrinsics) and not calls
    cams.to(torch.float64)
    assert calls == [1]
    far = torch.eye(4).repeat(1, 2, 1, 1)
    far[0, 1, 0, 3] = 1e6  # beyond float16's range
    with pytest.raises(ValueError, match="finite"):
        Cameras(K, far).to(torch.float16)  # the cast overflows
