"""The adapters between Cameras and the other camera forms, tested by round trips.

Oracles: cameras built by hand (random rotations from a QR decomposition, upper-triangular K with a
positive diagonal), and the identity ``from(to(x)) == x`` for every form.
"""

import pytest
import torch

from mvsblocks.geometry import Cameras, cameras_to_casmvsnet, projection_matrices, stage_cameras_from_casmvsnet
from mvsblocks.geometry.cameras import cameras_from_projection_matrices
from mvsblocks.validation import RangeError, ShapeError


def _random_cameras(B=2, V=4, dtype=torch.float64, seed=0):
    g = torch.Generator().manual_seed(seed)
    q, r = torch.linalg.qr(torch.randn(B, V, 3, 3, generator=g, dtype=dtype))
    rot = q * torch.sign(torch.diagonal(r, dim1=-2, dim2=-1))[..., None, :]
    rot = rot * torch.sign(torch.linalg.det(rot))[..., None, None]  # a proper rotation, det = +1
    E = torch.eye(4, dtype=dtype).repeat(B, V, 1, 1)
    E[..., :3, :3] = rot
    E[..., :3, 3] = 100.0 * torch.randn(B, V, 3, generator=g, dtype=dtype)
    K = torch.zeros(B, V, 3, 3, dtype=dtype)
    K[..., 0, 0] = 500.0 + 300.0 * torch.rand(B, V, generator=g, dtype=dtype)
    K[..., 1, 1] = 500.0 + 300.0 * torch.rand(B, V, generator=g, dtype=dtype)
    K[..., 0, 1] = torch.randn(B, V, generator=g, dtype=dtype)  # a skew is recovered as well
    K[..., 0, 2], K[..., 1, 2], K[..., 2, 2] = 320.0, 240.0, 1.0
    return Cameras(K, E)


def test_projection_matrices_round_trip_in_float64():
    cams = _random_cameras()
    back = cameras_from_projection_matrices(cams.projection_matrices())
    torch.testing.assert_close(back.intrinsics, cams.intrinsics, rtol=0, atol=1e-9)
    torch.testing.assert_close(back.extrinsics, cams.extrinsics, rtol=0, atol=1e-9)
    torch.testing.assert_close(back.projection_matrices(), projection_matrices(cams.intrinsics, cams.extrinsics))


def test_projection_matrices_round_trip_in_float32_keeps_the_dtype():
    cams = _random_cameras(dtype=torch.float32, seed=1)
    back = cameras_from_projection_matrices(cams.projection_matrices())
    assert back.intrinsics.dtype == torch.float32 and back.extrinsics.dtype == torch.float32
    torch.testing.assert_close(back.intrinsics, cams.intrinsics, rtol=1e-5, atol=1e-3)
    torch.testing.assert_close(back.extrinsics[..., :3, :3], cams.extrinsics[..., :3, :3], rtol=0, atol=1e-5)
    torch.testing.assert_close(back.extrinsics[..., :3, 3], cams.extrinsics[..., :3, 3], rtol=1e-4, atol=1e-3)


@pytest.mark.parametrize("scale", [3.7, -2.0])
def test_a_projection_known_up_to_scale_gives_the_same_cameras(scale):
    cams = _random_cameras(seed=2)
    proj = cams.projection_matrices()
    proj[..., :3, :] *= scale
    back = cameras_from_projection_matrices(proj)
    torch.testing.assert_close(back.intrinsics, cams.intrinsics, rtol=0, atol=1e-9)
    torch.testing.assert_close(back.extrinsics, cams.extrinsics, rtol=0, atol=1e-9)


def test_the_casmvsnet_dict_round_trip_gives_each_stage_exactly():
    cams = _random_cameras(dtype=torch.float32, seed=3)
    scales = (0.25, 0.5, 1.0)
    stages = stage_cameras_from_casmvsnet(cameras_to_casmvsnet(cams, scales))
    assert len(stages) == 3
    for stage, scale in zip(stages, scales):
        assert torch.equal(stage.intrinsics, cams.scaled(scale).intrinsics)
        assert torch.equal(stage.extrinsics, cams.extrinsics)


def test_cat_joins_batches_and_select_views_undoes_nothing():
    cams = _random_cameras(B=3, seed=4)
    parts = [Cameras(cams.intrinsics[b : b + 1], cams.extrinsics[b : b + 1]) for b in range(3)]
    joined = Cameras.cat(parts)
    assert torch.equal(joined.intrinsics, cams.intrinsics) and torch.equal(joined.extrinsics, cams.extrinsics)
    with pytest.raises(TypeError, match="Cameras"):
        Cameras.cat([])


def test_bad_projection_matrices_are_refused_naming_the_argument():
    cams = _random_cameras(seed=5)
    layout = cameras_to_casmvsnet(cams)["stage3"]
    with pytest.raises(ShapeError, match=r"`proj` must have shape \(B, V, 4, 4\).*CasMVSNet") as caught:
        cameras_from_projection_matrices(layout)
    assert caught.value.argument == "proj"
    singular = cams.projection_matrices()
    singular[0, 1, 2, :3] = 0.0
    with pytest.raises(RangeError, match="`proj` must be invertible") as caught:
        cameras_from_projection_matrices(singular)
    assert caught.value.argument == "proj" and caught.value.got == (0, 1)
