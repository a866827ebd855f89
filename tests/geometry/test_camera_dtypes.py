"""Cameras and the functions that take K and E together refuse tensors of two dtypes (or devices) at once."""

from __future__ import annotations

import pytest
import torch

from mvsblocks.geometry import Cameras, depth_to_points, project_points, projection_matrices, relative_pose

K = torch.tensor([[100.0, 0, 32], [0, 100, 24], [0, 0, 1]]).expand(1, 2, 3, 3).contiguous()
E = torch.eye(4).repeat(1, 2, 1, 1)


def test_cameras_of_two_dtypes_are_refused_when_built():
    with pytest.raises(TypeError, match=r"`extrinsics` has dtype torch.float32 but `intrinsics` has torch.float64"):
        Cameras(K.double(), E.float())
    with pytest.raises(TypeError, match="`extrinsics` has dtype torch.float64 but `intrinsics` has torch.float32"):
        Cameras.unchecked(K, E.double())
    assert Cameras(K.double(), E.double()).projection_matrices().dtype == torch.float64


def test_the_functions_of_k_and_e_refuse_two_dtypes():
    with pytest.raises(TypeError, match="`extrinsics` has dtype torch.float32 but `intrinsics` has torch.float64"):
        projection_matrices(K.double(), E)
    with pytest.raises(TypeError, match="`src_extrinsics` has dtype torch.float64 but `ref_extrinsics`"):
        relative_pose(E, E.double())
    depth = torch.full((1, 4, 5), 2.0)
    with pytest.raises(TypeError, match="`intrinsics` has dtype torch.float64 but `depth` has torch.float32"):
        depth_to_points(depth, K[:, 0].double(), E[:, 0])
    with pytest.raises(TypeError, match="`extrinsics` has dtype torch.float64 but `points` has torch.float32"):
        project_points(torch.ones(1, 3, 3), K[:, 0], E[:, 0].double())
