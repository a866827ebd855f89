"""The plane-sweep grid: bitwise the official construction, accurate against float64, no host sync."""

import math

import pytest
import torch
from torch.overrides import TorchFunctionMode

from mvsblocks.geometry.homography_grid import (
    grid_from_maps,
    homogeneous_pixels,
    homography_grid,
    homography_grid_maps,
    relative_projection,
)
from tests._helpers import intrinsics, proj, rotation_y, translation

H, W = 12, 16


def _src_T_ref(B=2, angle=0.1, baseline=0.3, dtype=torch.float32):
    """``src_P @ inv(ref_P)`` of ``B`` slightly different rigs."""
    K = intrinsics(30.0, (W - 1) / 2, (H - 1) / 2)
    ref = torch.stack([proj(K, translation()) for _ in range(B)])
    src = torch.stack([proj(K, rotation_y(angle * (b + 1)) @ translation(-baseline, 0.05 * b)) for b in range(B)])
    return relative_projection(src.to(dtype), ref.to(dtype))


def _official_grid(src_T_ref, depth, height, width):
    """CasMVSNet's ``homo_warping`` grid, written out: rotate, scale by depth, translate, divide, normalise."""
    B, D = depth.shape[:2]
    rot, trans = src_T_ref[:, :3, :3], src_T_ref[:, :3, 3:4]
    y, x = torch.meshgrid(torch.arange(height, dtype=rot.dtype), torch.arange(width, dtype=rot.dtype), indexing="ij")
    xyz = torch.stack((x.reshape(-1), y.reshape(-1), torch.ones(height * width, dtype=rot.dtype)))
    xyz = xyz.unsqueeze(0).repeat(B, 1, 1)
    rot_xyz = torch.matmul(rot, xyz)
    rot_depth_xyz = rot_xyz.unsqueeze(2).repeat(1, 1, D, 1) * depth.view(B, 1, D, -1)
    proj_xyz = rot_depth_xyz + trans.view(B, 3, 1, 1)
    proj_xy = proj_xyz[:, :2] / proj_xyz[:, 2:3]
    grid = torch.stack((proj_xy[:, 0] / ((width - 1) / 2) - 1, proj_xy[:, 1] / ((height - 1) / 2) - 1), dim=3)
    return grid.view(B, D, height, width, 2)


def _hypotheses(kind, B=2, D=5, dtype=torch.float32):
    torch.manual_seed(0)
    planes = torch.linspace(1.5, 6.0, D, dtype=dtype).expand(B, D)
    if kind == "planes":
        return planes.contiguous()
    return planes[..., None, None] + 0.3 * torch.rand(B, 1, H, W, dtype=dtype)


@pytest.mark.parametrize("kind", ["planes", "per_pixel"])
@pytest.mark.parametrize("grad", [False, True])
def test_grid_is_bitwise_the_official_construction(kind, grad):
    """Official checkpoints' last stages amplify a grid ulp: the grid keeps the official rounding."""
    T = _src_T_ref()
    hyp = _hypotheses(kind)
    expected = _official_grid(T, hyp, H, W)
    with torch.set_grad_enabled(grad):
        grid, in_front = homography_grid(T, hyp.requires_grad_(grad), (H, W), (H, W))
    assert in_front.all()
    assert grid.requires_grad == grad
    assert torch.equal(grid.detach(), expected)


@pytest.mark.parametrize("kind", ["planes", "per_pixel"])
def test_grid_is_accurate_against_float64(kind):
    T = _src_T_ref()
    hyp = _hypotheses(kind)
    grid, _ = homography_grid(T, hyp, (H, W), (H, W))
    exact, _ = homography_grid(T.double(), hyp.double(), (H, W), (H, W))  # the same float32 cameras
    pixels = (grid.double() - exact) * torch.tensor([(W - 1) / 2, (H - 1) / 2], dtype=torch.float64)
    assert pixels.abs().max() <= 1e-5 * max(H, W)


def test_maps_are_reused_across_depth_chunks():
    T = _src_T_ref()
    hyp = _hypotheses("per_pixel", D=7)
    pixels = homogeneous_pixels((H, W), T.device, T.dtype)
    maps = homography_grid_maps(T, (H, W), (H, W), pixels)
    assert maps.rays.shape == (2, 3, H * W) and maps.translation.shape == (2, 3, 1)
    whole, whole_front = homography_grid(T, hyp, (H, W), (H, W))
    for start, stop in [(0, 3), (3, 7)]:
        grid, in_front = grid_from_maps(maps, hyp[:, start:stop])
        assert torch.equal(grid, whole[:, start:stop]) and torch.equal(in_front, whole_front[:, start:stop])


def test_expanded_planes_equal_planes():
    T = _src_T_ref()
    planes = _hypotheses("planes")
    grid, _ = homography_grid(T, planes, (H, W), (H, W))
    expanded, _ = homography_grid(T, planes[..., None, None].expand(2, 5, H, W), (H, W), (H, W))
    assert torch.equal(grid, expanded)


@pytest.mark.parametrize("grad", [False, True])
def test_points_behind_the_camera_sample_padding_without_inf_or_nan(grad):
    T = _src_T_ref(B=1, angle=math.pi / 2, baseline=0.0)  # the source looks sideways: half the rays behind it
    hyp = torch.tensor([[0.5, 2.0, 8.0]]).requires_grad_(grad)
    with torch.set_grad_enabled(grad):
        grid, in_front = homography_grid(T, hyp, (H, W), (H, W))
    z = (T[:, :3, :3] @ homogeneous_pixels((H, W), T.device, T.dtype))[:, 2]  # z / depth, t_z = 0
    assert torch.equal(in_front[0], (z.view(1, H, W) * hyp.detach()[0, :, None, None]) > 1e-6)
    assert 0 < in_front.sum() < in_front.numel()
    assert torch.isfinite(grid).all()
    assert (grid.detach()[~in_front] == 3.0).all()


class _SyncRecorder(TorchFunctionMode):
    """Records the tensor methods that copy a value to the host (a device synchronisation)."""

    SYNCS = frozenset({"__bool__", "item", "tolist", "__int__", "__float__", "nonzero", "cpu", "numpy"})

    def __init__(self):
        super().__init__()
        self.syncs = []

    def __torch_function__(self, func, types, args=(), kwargs=None):
        if getattr(func, "__name__", "") in self.SYNCS:
            self.syncs.append(func.__name__)
        return func(*args, **(kwargs or {}))


@pytest.mark.parametrize("angle", [0.1, math.pi / 2])  # all points in front, or some behind the camera
def test_the_grid_never_synchronises(angle):
    T = _src_T_ref(B=1, angle=angle)
    hyp = _hypotheses("per_pixel", B=1)
    with torch.no_grad(), _SyncRecorder() as recorder:
        homography_grid(T, hyp, (H, W), (H, W))
    assert recorder.syncs == []
