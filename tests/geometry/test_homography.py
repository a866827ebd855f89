import math

import pytest
import torch

from mvsblocks.geometry import (
    Cameras,
    DifferentiableHomography,
    HomographyWarpOutput,
    homography_warp,
    homography_warp_with_mask,
)
from tests._helpers import intrinsics, proj, rotation_y, translation


def _naive_bilinear(image: torch.Tensor, u: float, v: float) -> torch.Tensor:
    """Bilinear sample of (C, H, W) at pixel (u, v) with zero padding; pixel centres at integers."""
    C, H, W = image.shape
    u0, v0 = math.floor(u), math.floor(v)
    out = torch.zeros(C, dtype=image.dtype)
    for dv in (0, 1):
        for du in (0, 1):
            x, y = u0 + du, v0 + dv
            weight = (1 - abs(u - x)) * (1 - abs(v - y))
            if 0 <= x < W and 0 <= y < H:
                out += weight * image[:, y, x]
    return out


def _naive_warp(src, K_ref, E_ref, K_src, E_src, depth):
    """Per-pixel loop: back-project, transform, project, sample. depth: (D, H, W)."""
    C, H, W = src.shape
    D = depth.shape[0]
    out = torch.zeros(C, D, H, W, dtype=src.dtype)
    K_inv, E_ref_inv = torch.linalg.inv(K_ref), torch.linalg.inv(E_ref)
    for d in range(D):
        for v in range(H):
            for u in range(W):
                ray = K_inv @ torch.tensor([u, v, 1.0], dtype=src.dtype)
                world = E_ref_inv @ torch.cat([ray * depth[d, v, u], torch.ones(1, dtype=src.dtype)])
                cam = (E_src @ world)[:3]
                if cam[2] <= 0:
                    continue
                pix = K_src @ cam
                out[:, d, v, u] = _naive_bilinear(src, float(pix[0] / pix[2]), float(pix[1] / pix[2]))
    return out


def _pair(baseline=0.2, angle=0.0, f=30.0, H=12, W=16):
    K = intrinsics(f, (W - 1) / 2, (H - 1) / 2)
    E_ref = translation()
    E_src = rotation_y(angle) @ translation(-baseline)
    return K, E_ref, E_src


def test_identical_cameras_give_identity_warp():
    K, E, _ = _pair()
    P = proj(K, E)[None].float()
    x = torch.rand(2, 5, 12, 16)
    out = homography_warp(x, P.expand(2, 4, 4), P.expand(2, 4, 4), torch.tensor([[1.0, 2.0, 7.5]]).expand(2, 3))
    for d in range(3):
        assert torch.allclose(out[:, :, d], x, atol=1e-5)


def test_fronto_parallel_plane_shifts_by_f_b_over_z():
    f, b, H, W = 30.0, 0.2, 12, 16
    K, E_ref, E_src = _pair(b, f=f, H=H, W=W)
    x_coord = torch.arange(W, dtype=torch.float64).expand(1, 1, H, W)  # a feature equal to the column index
    depths = torch.tensor([[2.0, 3.0, 6.0]], dtype=torch.float64)
    out = homography_warp_with_mask(x_coord, proj(K, E_src)[None], proj(K, E_ref)[None], depths)
    for d, z in enumerate(depths[0].tolist()):
        shift = f * b / z
        expected = torch.arange(W, dtype=torch.float64) - shift
        valid = out.mask[0, d, 0]
        assert valid.sum() == (expected >= 0).sum()
        assert torch.allclose(out.warped[0, 0, d, 0][valid], expected[valid], atol=1e-9)


def test_slanted_plane_per_pixel_hypotheses_match_naive_loop():
    K, E_ref, E_src = _pair(baseline=0.3, angle=0.08, H=6, W=8)
    H, W = 6, 8
    u = torch.arange(W, dtype=torch.float64).expand(H, W)
    v = torch.arange(H, dtype=torch.float64)[:, None].expand(H, W)
    base = 2.0 + 0.05 * u + 0.03 * v  # a slanted plane's depth, then +-offsets as per-pixel hypotheses
    depth = torch.stack([base - 0.3, base, base + 0.4])
    src = torch.rand(3, H, W, dtype=torch.float64)
    expected = _naive_warp(src, K, E_ref, K, E_src, depth)
    out = homography_warp(src[None], proj(K, E_src)[None], proj(K, E_ref)[None], depth[None])
    assert torch.allclose(out[0], expected, atol=1e-10)


def test_rotated_planes_match_naive_loop():
    K, E_ref, E_src = _pair(baseline=0.1, angle=-0.15, H=5, W=7)
    src = torch.rand(2, 5, 7, dtype=torch.float64)
    planes = torch.tensor([1.5, 2.5], dtype=torch.float64)
    expected = _naive_warp(src, K, E_ref, K, E_src, planes.view(2, 1, 1).expand(2, 5, 7))
    out = homography_warp(src[None], proj(K, E_src)[None], proj(K, E_ref)[None], planes[None])
    assert torch.allclose(out[0], expected, atol=1e-10)


def test_points_behind_camera_are_masked_and_finite():
    K = intrinsics(20.0, 7.5, 5.5)
    E_ref = translation()
    E_src = rotation_y(math.pi) @ translation(0.0, 0.0, -1.0)  # source looks back at the reference
    src = torch.rand(1, 2, 12, 16)
    out = homography_warp_with_mask(
        src, proj(K, E_src)[None].float(), proj(K, E_ref)[None].float(), torch.tensor([[0.5, 2.0]])
    )
    assert torch.isfinite(out.warped).all()
    # depth 2 lies behind the source camera (at z = -1 in its frame): nothing valid, all zeros
    assert not out.mask[0, 1].any() and out.warped[0, :, 1].abs().max() == 0


def test_mask_flags_points_outside_the_source_image():
    K, E_ref, E_src = _pair(baseline=1.0, f=30.0)
    out = homography_warp_with_mask(
        torch.ones(1, 1, 12, 16), proj(K, E_src)[None].float(), proj(K, E_ref)[None].float(), torch.tensor([[5.0]])
    )
    shift = 30.0 * 1.0 / 5.0
    columns = torch.arange(16) - shift
    assert torch.equal(out.mask[0, 0, 0], columns >= 0)


def test_gradcheck_features_and_hypotheses():
    K, E_ref, E_src = _pair(baseline=0.25, angle=0.05, H=5, W=6)
    src = torch.rand(1, 2, 5, 6, dtype=torch.float64, requires_grad=True)
    hyp = (2.0 + torch.rand(1, 3, 5, 6, dtype=torch.float64)).requires_grad_()
    P_src, P_ref = proj(K, E_src)[None], proj(K, E_ref)[None]
    assert torch.autograd.gradcheck(lambda s: homography_warp(s, P_src, P_ref, hyp.detach()), (src,))
    assert torch.autograd.gradcheck(
        lambda s, h: homography_warp(s, P_src, P_ref, h, hypotheses_grad=True), (src, hyp), atol=1e-6
    )


def test_hypotheses_get_no_gradient_by_default():
    K, E_ref, E_src = _pair()
    hyp = torch.full((1, 2), 3.0, requires_grad=True)
    src = torch.rand(1, 1, 12, 16, requires_grad=True)
    homography_warp(src, proj(K, E_src)[None].float(), proj(K, E_ref)[None].float(), hyp).sum().backward()
    assert hyp.grad is None and src.grad is not None and src.grad.abs().sum() > 0


def test_grid_stays_float32_under_autocast():
    K, E_ref, E_src = _pair(baseline=0.3, f=300.0, H=32, W=1600)
    src = torch.rand(1, 4, 32, 1600)
    P_src, P_ref = proj(K, E_src)[None].float(), proj(K, E_ref)[None].float()
    hyp = torch.tensor([[2.0, 3.0]])
    reference = homography_warp(src, P_src, P_ref, hyp)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = homography_warp(src.bfloat16(), P_src, P_ref, hyp)
    assert out.dtype == torch.float32
    # only the bf16 rounding of the features remains; a bf16 grid would be pixels off at W=1600
    assert (out - reference).abs().max() < 1e-2


def test_module_matches_function():
    K, E_ref, E_src = _pair()
    P_src, P_ref = proj(K, E_src)[None].float(), proj(K, E_ref)[None].float()
    x, hyp = torch.rand(1, 3, 12, 16), torch.tensor([[2.0, 4.0]])
    module = DifferentiableHomography()
    assert torch.equal(module(x, P_src, P_ref, hyp), homography_warp(x, P_src, P_ref, hyp))
    out = module.with_mask(x, P_src, P_ref, hyp)
    reference = homography_warp_with_mask(x, P_src, P_ref, hyp)
    assert torch.equal(out.warped, reference.warped) and torch.equal(out.mask, reference.mask)


def test_each_warp_function_returns_one_type_and_return_mask_is_gone():
    K, E_ref, E_src = _pair()
    P_src, P_ref = proj(K, E_src)[None].float(), proj(K, E_ref)[None].float()
    x, hyp = torch.rand(1, 3, 12, 16), torch.tensor([[2.0, 4.0]])
    assert isinstance(homography_warp(x, P_src, P_ref, hyp), torch.Tensor)
    assert isinstance(homography_warp_with_mask(x, P_src, P_ref, hyp), HomographyWarpOutput)
    with pytest.raises(TypeError, match="return_mask"):
        homography_warp(x, P_src, P_ref, hyp, return_mask=True)
    with pytest.raises(TypeError, match="return_mask"):
        DifferentiableHomography(return_mask=True)
    with pytest.raises(TypeError):
        DifferentiableHomography(True)  # keyword-only settings


def test_cameras_give_the_numbers_of_the_projection_matrices():
    """Oracle: the raw form. ``Cameras`` of one view each, in every warp entry point, give the same bits."""
    K, E_ref, E_src = _pair(angle=0.1)
    cams = Cameras(K.float().expand(2, 2, 3, 3), torch.stack([E_ref, E_src]).float().expand(2, 2, 4, 4))
    P = cams.projection_matrices()
    src_cam, ref_cam = cams.select_views([1]), cams.select_views([0])
    x, hyp = torch.rand(2, 3, 12, 16), torch.tensor([[2.0, 4.0, 9.0]]).expand(2, 3)
    raw = homography_warp(x, P[:, 1], P[:, 0], hyp)
    assert torch.allclose(P[0, 1].double(), proj(K, E_src), atol=1e-5)
    assert torch.equal(homography_warp(x, src_cam, ref_cam, hyp), raw)
    assert torch.equal(homography_warp(x, src_cam, P[:, 0], hyp), raw)  # the forms mix
    masked = homography_warp_with_mask(x, src_cam, ref_cam, hyp)
    expected = homography_warp_with_mask(x, P[:, 1], P[:, 0], hyp)
    assert torch.equal(masked.warped, expected.warped) and torch.equal(masked.mask, expected.mask)
    module = DifferentiableHomography()
    assert torch.equal(module(x, src_cam, ref_cam, hyp), raw)
    assert torch.equal(module.with_mask(x, src_cam, ref_cam, hyp).mask, expected.mask)
    with pytest.raises(ValueError, match=r"`src_proj` as Cameras must hold one view.*V=2"):
        homography_warp(x, cams, ref_cam, hyp)
    with pytest.raises(ValueError, match="`ref_proj` has B=2"):
        homography_warp(x[:1], Cameras(K[None, None].float(), E_src[None, None].float()), ref_cam, hyp[:1])


def test_half_pixel_compatibility_mode_differs_by_half_a_pixel():
    K, E, _ = _pair()
    P = proj(K, E)[None].float()
    x = torch.arange(16.0).expand(1, 1, 12, 16)
    out = homography_warp(x, P, P, torch.tensor([[1.0]]), align_corners=False)
    # grid_sample(align_corners=False) with the (W-1) normalisation samples at u * (W/(W-1)) - 1/2
    expected = torch.arange(16.0) * 16 / 15 - 0.5
    inside = (expected >= 0) & (expected <= 15)
    assert torch.allclose(out[0, 0, 0, 6][inside], expected[inside], atol=1e-5)  # an interior row


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"src_features": torch.rand(1, 2, 8)}, ValueError, r"`src_features` must have shape \(B, C, H, W\)"),
        ({"src_proj": torch.rand(1, 3, 4)}, ValueError, r"`src_proj` must have shape \(B, 4, 4\)"),
        ({"depth_hypotheses": torch.rand(1, 2, 3)}, ValueError, r"`depth_hypotheses` must have shape \(B, D\) or"),
        ({"depth_hypotheses": torch.ones(2, 2)}, ValueError, r"`depth_hypotheses` has B=2"),
        ({"src_features": torch.ones(1, 2, 8, 8, dtype=torch.long)}, TypeError, "`src_features` must be a floating"),
        ({"depth_hypotheses": torch.tensor([[1.0, float("nan")]])}, ValueError, "`depth_hypotheses` must be finite"),
        ({"depth_hypotheses": torch.tensor([[1.0, -1.0]])}, ValueError, "`depth_hypotheses` must be strictly positive"),
        ({"ref_proj": torch.zeros(1, 4, 4)}, ValueError, "`ref_proj` must be invertible"),
    ],
)
def test_bad_inputs_raise_clear_errors(kwargs, error, match):
    args = {
        "src_features": torch.rand(1, 2, 8, 8),
        "src_proj": torch.eye(4)[None],
        "ref_proj": torch.eye(4)[None],
        "depth_hypotheses": torch.ones(1, 2),
    }
    args.update(kwargs)
    with pytest.raises(error, match=match):
        homography_warp(**args)
