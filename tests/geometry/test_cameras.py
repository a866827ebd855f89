import pytest
import torch

from mvsblocks.geometry import (
    Cameras,
    cameras_from_casmvsnet,
    cameras_to_casmvsnet,
    casmvsnet_projection_matrices,
    projection_matrices,
    relative_pose,
    scale_intrinsics,
)
from tests._helpers import intrinsics, proj, rotation_y, translation


def _cams(B=2, V=3):
    K = torch.stack([intrinsics(100.0 + v, 40.0, 30.0) for v in range(V)]).expand(B, V, 3, 3).clone()
    E = torch.stack([rotation_y(0.1 * v) @ translation(-10.0 * v, 1.0, 5.0) for v in range(V)])
    return Cameras(K, E.expand(B, V, 4, 4).clone())


def test_projection_matrix_is_padded_K_times_E():
    cams = _cams()
    P = cams.projection_matrices()
    for v in range(3):
        assert torch.allclose(P[0, v], proj(cams.intrinsics[0, v], cams.extrinsics[0, v]))


def test_projection_maps_world_point_to_pixel_times_depth():
    K, E = intrinsics(80.0, 20.0, 10.0), rotation_y(0.2) @ translation(1.0, 2.0, 30.0)
    X = torch.tensor([0.5, -1.0, 3.0, 1.0], dtype=torch.float64)
    cam = E @ X
    expected_uv = (K @ cam[:3])[:2] / cam[2]
    out = projection_matrices(K, E) @ X
    assert torch.allclose(out[:2] / out[2], expected_uv)
    assert torch.isclose(out[2], cam[2])


def test_scale_intrinsics_stride_and_resize():
    K = intrinsics(100.0, 39.5, 29.5)
    stride = scale_intrinsics(K, 0.25)
    assert torch.allclose(stride[:2], K[:2] * 0.25) and stride[2].equal(K[2])
    # resize: the image corner (-0.5, -0.5) must stay the corner after scaling
    resized = scale_intrinsics(K, (0.5, 0.25), mode="resize")
    assert resized[0, 2] == pytest.approx(0.5 * (39.5 + 0.5) - 0.5)
    assert resized[1, 2] == pytest.approx(0.25 * (29.5 + 0.5) - 0.5)
    assert resized[0, 0] == pytest.approx(50.0) and resized[1, 1] == pytest.approx(25.0)


def test_relative_pose_composes_to_source_extrinsic():
    cams = _cams()
    rel = cams.relative_poses()
    assert torch.allclose(rel[:, 0], torch.eye(4, dtype=torch.float64).expand(2, 4, 4))
    assert torch.allclose(rel @ cams.extrinsics[:, :1], cams.extrinsics, atol=1e-12)
    assert torch.allclose(relative_pose(cams.extrinsics[:, 0], cams.extrinsics[:, 2]), rel[:, 2])


def test_centers_project_to_camera_origin():
    cams = _cams()
    centers = cams.centers()
    homogeneous = torch.cat([centers, torch.ones_like(centers[..., :1])], dim=-1)
    in_camera = torch.einsum("bvij,bvj->bvi", cams.extrinsics, homogeneous)
    assert torch.allclose(in_camera[..., :3], torch.zeros_like(in_camera[..., :3]), atol=1e-10)


def test_casmvsnet_layout_round_trip():
    cams = _cams()
    layout = cameras_to_casmvsnet(cams, (0.25, 0.5, 1.0))
    assert set(layout) == {"stage1", "stage2", "stage3"}
    assert layout["stage1"].shape == (2, 3, 2, 4, 4)
    back = cameras_from_casmvsnet(layout["stage3"])
    assert torch.equal(back.intrinsics, cams.intrinsics) and torch.equal(back.extrinsics, cams.extrinsics)
    stage1 = cameras_from_casmvsnet(layout["stage1"])
    assert torch.allclose(stage1.intrinsics[..., :2, :], cams.intrinsics[..., :2, :] * 0.25)
    # the combined 4x4 matrices equal the official src_proj_new construction
    combined = casmvsnet_projection_matrices(layout["stage2"])
    assert torch.allclose(combined, cams.scaled(0.5).projection_matrices())


def test_select_views_reorders():
    cams = _cams()
    sub = cams.select_views([2, 0])
    assert sub.num_views == 2 and torch.equal(sub.extrinsics[:, 0], cams.extrinsics[:, 2])


@pytest.mark.parametrize(
    "K, E, match",
    [
        (torch.eye(3).expand(1, 2, 3, 3), torch.eye(4).expand(1, 3, 4, 4), r"\(B, V\)"),
        (torch.eye(3)[:2], torch.eye(4).expand(1, 2, 4, 4), r"`intrinsics` must have shape \(B, V, 3, 3\)"),
        (
            torch.eye(3).expand(1, 2, 3, 3),
            torch.eye(4)[:, :3].expand(1, 2, 4, 3),
            r"`extrinsics` must have shape \(B, V, 4, 4\)",
        ),
    ],
)
def test_camera_errors_name_argument_and_shape(K, E, match):
    with pytest.raises(ValueError, match=match):
        Cameras(K, E)


def test_camera_dtype_error():
    with pytest.raises(TypeError, match="`intrinsics` must be a floating-point"):
        Cameras(torch.eye(3, dtype=torch.long).expand(1, 2, 3, 3), torch.eye(4).expand(1, 2, 4, 4))


def test_scale_errors():
    with pytest.raises(ValueError, match="`mode`"):
        scale_intrinsics(torch.eye(3), 0.5, mode="bad")
    with pytest.raises(ValueError, match="`scale` must be positive"):
        scale_intrinsics(torch.eye(3), 0.0)
