"""geometric_consistency and the thresholds on hand-built rigs, and against a naive per-pixel loop."""

from __future__ import annotations

import math

import pytest
import torch

from mvsblocks.fusion import FusionConfig, FusionView, fuse_depth_maps, geometric_consistency
from tests._helpers import intrinsics, rotation_y, translation

# a fronto-parallel plane at depth 100 seen by cameras 10 apart along +x with f = 80: a shift of 8 px
F_PX, BASELINE, Z, H, W = 80.0, 10.0, 100.0, 12, 24
K = intrinsics(F_PX, (W - 1) / 2, (H - 1) / 2)
SHIFT = F_PX * BASELINE / Z


def camera(i: int) -> torch.Tensor:
    return translation(tx=-BASELINE * i)  # camera i sits at x = i * BASELINE


def source_plane(scale: float = 1.0) -> torch.Tensor:
    return torch.full((H, W), Z * scale, dtype=torch.float64)


def check(scale: float, pixel_threshold: float, depth_threshold: float) -> torch.Tensor:
    plane = source_plane()
    out = geometric_consistency(
        plane, K, camera(0), source_plane(scale), K, camera(1), pixel_threshold, depth_threshold
    )
    return out.mask[:, 9:]  # columns whose projection (u - 8 px) stays inside the source


def test_exact_plane_is_consistent_where_it_projects_inside():
    out = geometric_consistency(source_plane(), K, camera(0), source_plane(), K, camera(1))
    assert out.mask[:, 8:].all() and not out.mask[:, :8].any()  # u - 8 < 0 leaves the source image
    assert torch.allclose(out.depth[:, 8:], source_plane()[:, 8:]) and (out.depth[:, :8] == 0).all()


@pytest.mark.parametrize(("threshold", "consistent"), [(0.7, False), (0.75, True)])
def test_pixel_threshold(threshold, consistent):
    # source depth 10 % too far: reprojection error = shift * e / (1 + e) = 0.727 px, depth error 10 %
    assert abs(SHIFT * 0.1 / 1.1 - 0.7273) < 1e-4
    assert check(1.1, threshold, 1.0).all() == consistent and check(1.1, threshold, 1.0).any() == consistent


@pytest.mark.parametrize(("threshold", "consistent"), [(0.099, False), (0.101, True)])
def test_depth_threshold(threshold, consistent):
    mask = check(1.1, 10.0, threshold)
    assert mask.all() == consistent and mask.any() == consistent


def plane_views(confidence: float = 1.0, num_views: int = 3) -> list[FusionView]:
    return [
        FusionView(
            source_plane(), torch.full((H, W), confidence), torch.rand(3, H, W, dtype=torch.float64), K, camera(i)
        )
        for i in range(num_views)
    ]


def test_min_views_counts_consistent_sources():
    views, pairs = plane_views(), [[1, 2], [0, 2], [0, 1]]
    counts = [fuse_depth_maps(views, pairs, FusionConfig(min_views=m)).points.shape[0] for m in (0, 1, 2, 3)]
    # reference 0 sees source 1 for u >= 8 and source 2 for u >= 16; view 1: u >= 8 (view 2) and u <= 15 (view 0)
    # view 2 sees views 1 and 0 for u <= 15 and u <= 7
    per_view = {0: (W, W - 8, W - 16), 1: (W, W, W - 16), 2: (W, 16, 8)}
    expected = [sum(H * v[min(m, 2)] if m < 3 else 0 for v in per_view.values()) for m in (0, 1, 2, 3)]
    assert counts == expected


def test_conf_threshold_is_strict():
    pairs = [[1, 2], [0, 2], [0, 1]]
    at = fuse_depth_maps(plane_views(0.8), pairs, FusionConfig(min_views=0))
    above = fuse_depth_maps(plane_views(0.8 + 1e-6), pairs, FusionConfig(min_views=0))
    assert at.points.shape[0] == 0 and above.points.shape[0] == 3 * H * W


def test_fused_depth_is_the_mean_of_the_consistent_depths():
    views = plane_views(num_views=2)
    views[1] = views[1]._replace(depth=source_plane(1.004))  # consistent within 1 %, reprojects to 100.4
    cloud = fuse_depth_maps(views, [[1], []], FusionConfig(min_views=1))
    assert cloud.points.shape[0] == H * (W - 8)
    assert torch.allclose(
        cloud.points[:, 2].double(), torch.full((H * (W - 8),), (Z + 100.4) / 2, dtype=torch.float64), atol=1e-4
    )


def bilinear_naive(depth, u, v):
    """Bilinear read at (u, v) using neighbours of non-zero weight only; None if one is missing or invalid."""
    rows, cols = depth.shape
    u0, v0 = math.floor(u), math.floor(v)
    total = 0.0
    for du, dv in ((0, 0), (1, 0), (0, 1), (1, 1)):
        weight = (1 - abs(u - (u0 + du))) * (1 - abs(v - (v0 + dv)))
        if weight <= 1e-12:
            continue
        x, y = u0 + du, v0 + dv
        if not (0 <= x < cols and 0 <= y < rows) or not depth[y, x] > 0:
            return None
        total += weight * float(depth[y, x])
    return total


def consistency_naive(ref_depth, K_ref, E_ref, src_depth, K_src, E_src, pix, rel):
    """The official definition, pixel by pixel in float64."""
    mask = torch.zeros(ref_depth.shape, dtype=torch.bool)
    out = torch.zeros(ref_depth.shape, dtype=torch.float64)
    ref_T_world, src_T_world = E_ref, E_src
    for y in range(ref_depth.shape[0]):
        for x in range(ref_depth.shape[1]):
            d = float(ref_depth[y, x])
            if not d > 0:
                continue
            world = torch.linalg.solve(
                ref_T_world, torch.cat([torch.linalg.solve(K_ref, torch.tensor([x, y, 1.0])) * d, torch.ones(1)])
            )
            cam = (src_T_world @ world)[:3]
            if not cam[2] > 0:
                continue
            u, v = (K_src @ (cam / cam[2]))[:2].tolist()
            sampled = bilinear_naive(src_depth, u, v)
            if sampled is None:
                continue
            src_point = torch.cat([torch.linalg.solve(K_src, torch.tensor([u, v, 1.0])) * sampled, torch.ones(1)])
            back = (ref_T_world @ torch.linalg.solve(src_T_world, src_point))[:3]
            if not back[2] > 0:
                continue
            u2, v2 = (K_ref @ (back / back[2]))[:2].tolist()
            if math.hypot(u2 - x, v2 - y) < pix and abs(float(back[2]) - d) / d < rel:
                mask[y, x] = True
                out[y, x] = float(back[2])
    return mask, out


def test_vectorised_check_equals_a_naive_loop():
    torch.set_default_dtype(torch.float64)
    try:
        gen = torch.Generator().manual_seed(1)
        rows, cols = 9, 11
        K_ref = intrinsics(12.0, 5.0, 4.0)
        E_ref = torch.eye(4)
        E_src = translation(-1.5, 0.3, 0.2) @ rotation_y(0.05)
        K_src = intrinsics(11.0, 5.5, 4.2)
        yy, xx = torch.meshgrid(torch.arange(rows), torch.arange(cols), indexing="ij")
        ref_depth = 20.0 + 0.3 * xx + 0.1 * yy + 0.05 * torch.randn(rows, cols, generator=gen)
        src_depth = 20.0 + 0.28 * xx + 0.12 * yy + 0.05 * torch.randn(rows, cols, generator=gen)
        ref_depth[2, 3] = 0.0
        src_depth[4, 4] = float("nan")
        src_depth[6, 2] = -1.0
        for pix, rel in ((1.0, 0.01), (0.3, 0.003), (2.0, 0.05)):
            expected_mask, expected_depth = consistency_naive(
                ref_depth, K_ref, E_ref, src_depth, K_src, E_src, pix, rel
            )
            out = geometric_consistency(ref_depth, K_ref, E_ref, src_depth, K_src, E_src, pix, rel)
            assert out.mask.equal(expected_mask) and 0 < int(expected_mask.sum()) < rows * cols
            assert torch.allclose(out.depth, expected_depth, atol=1e-9)
    finally:
        torch.set_default_dtype(torch.float32)


def test_bad_shapes_name_the_argument():
    with pytest.raises(ValueError, match="ref_depth"):
        geometric_consistency(torch.ones(1, 4, 4), K, camera(0), source_plane(), K, camera(1))
    with pytest.raises(ValueError, match="src_depth"):
        geometric_consistency(source_plane(), K, camera(0), torch.ones(4), K, camera(1))
