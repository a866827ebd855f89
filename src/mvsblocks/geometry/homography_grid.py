"""The geometry of plane-sweep warping: reference pixels, the plane-induced homography grid, validity.

Convention:
    - Projection matrices are ``(B, 4, 4)``: ``P = pad(K) @ E`` at the features' resolution
      (:func:`mvsblocks.geometry.cameras.projection_matrices`), the CasMVSNet ``homo_warping`` convention.
    - A reference pixel ``(u, v)`` at depth ``d`` (camera z, scene units) maps to the source through
      ``src_T_ref @ [u d, v d, d, 1]`` with ``src_T_ref = src_P @ inv(ref_P)``.
    - Pixel centres sit at integer coordinates; the grid is normalised for
      ``grid_sample(align_corners=True)``: ``2 u / (W - 1) - 1``.
    - Points at or behind the source camera (z <= ``eps``) are moved outside the image: they sample
      zeros and never produce inf or NaN.
"""

from __future__ import annotations

from typing import Optional

import torch
from kornia.geometry import create_meshgrid

__all__ = ["homogeneous_pixels", "homography_grid", "inside_mask", "relative_projection", "sampling_dtype"]

_OUTSIDE = 3.0  # a normalised coordinate that samples only padding (at least one pixel beyond the border)


def sampling_dtype(dtype: torch.dtype) -> torch.dtype:
    """The dtype grids and sampled features are computed in: float64 for float64, else float32 (never half)."""
    return torch.float64 if dtype == torch.float64 else torch.float32


def _compact(hypotheses: torch.Tensor) -> torch.Tensor:
    """Planes ``(B, D)``, or ``(B, D, H, W)`` expanded from planes, as ``(B, D, 1, 1)``; else unchanged."""
    if hypotheses.dim() == 2:
        return hypotheses[..., None, None]
    if hypotheses.stride(-1) == 0 and hypotheses.stride(-2) == 0:
        return hypotheses[..., :1, :1]
    return hypotheses


def homogeneous_pixels(ref_size: tuple[int, int], device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    """``[u, v, 1]`` of every pixel of an ``(H, W)`` grid, row-major: ``(1, 3, H*W)``."""
    pixels = create_meshgrid(ref_size[0], ref_size[1], False, device, dtype).reshape(1, -1, 2)
    return torch.cat([pixels, torch.ones_like(pixels[..., :1])], dim=-1).transpose(1, 2)


def _source_points(
    src_T_ref: torch.Tensor,
    depth_hypotheses: torch.Tensor,
    ref_size: tuple[int, int],
    pixels: Optional[torch.Tensor] = None,
) -> torch.Tensor:
    """``src_T_ref @ [u d, v d, d, 1]`` for every reference pixel and hypothesis: ``(B, 3, D, H*W)``."""
    B, D = src_T_ref.shape[0], depth_hypotheses.shape[1]
    if pixels is None:
        pixels = homogeneous_pixels(ref_size, src_T_ref.device, src_T_ref.dtype)
    rays = torch.matmul(src_T_ref[:, :3, :3], pixels.to(src_T_ref.dtype))  # (B, 3, HW)
    depth = _compact(depth_hypotheses).to(src_T_ref.dtype).reshape(B, 1, D, -1)  # (B, 1, D, HW or 1)
    # the official order of operations (rotate, scale by depth, then translate) and its rounding:
    # a fused multiply-add would be faster but moves the grid by an ulp, which random features amplify
    points = rays.unsqueeze(2) * depth
    translation = src_T_ref[:, :3, 3].view(B, 3, 1, 1)
    return points + translation if points.requires_grad else points.add_(translation)


def homography_grid(
    src_T_ref: torch.Tensor,
    depth_hypotheses: torch.Tensor,
    ref_size: tuple[int, int],
    src_size: tuple[int, int],
    eps: float = 1e-6,
    pixels: Optional[torch.Tensor] = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The ``grid_sample`` grid of every reference pixel and hypothesis (no input checks).

    Args:
        src_T_ref: ``src_P @ inv(ref_P)``, ``(B, 4, 4)``.
        depth_hypotheses: ``(B, D)`` or ``(B, D, H, W)``.
        ref_size: reference grid ``(H, W)``.
        src_size: source image ``(H_src, W_src)``.
        eps: minimal depth in front of the source camera.
        pixels: the reference pixels from :func:`homogeneous_pixels`, to reuse across calls.

    Returns:
        ``(grid, in_front)``: align-corners-normalised source coordinates ``(B, D, H, W, 2)`` (x first;
        points at or behind the camera are moved outside the image) and the bool in-front mask
        ``(B, D, H, W)``.

    Convention:
        ``grid = (u / ((W_src - 1) / 2) - 1, v / ((H_src - 1) / 2) - 1)`` with ``(u, v)`` the source pixel.
    """
    height, width = ref_size
    B, D = src_T_ref.shape[0], depth_hypotheses.shape[1]
    points = _source_points(src_T_ref, depth_hypotheses, ref_size, pixels)
    z = points[:, 2]
    in_front = z > eps
    half_w, half_h = (src_size[1] - 1) / 2, (src_size[0] - 1) / 2
    if points.requires_grad or torch.compiler.is_compiling():  # compiled graphs fuse this themselves
        z = torch.where(in_front, z, torch.ones_like(z))
        grid = torch.stack([points[:, 0] / z / half_w - 1.0, points[:, 1] / z / half_h - 1.0], dim=-1)
        grid = torch.where(in_front[..., None], grid, torch.full_like(grid, _OUTSIDE)).clamp(-_OUTSIDE, _OUTSIDE)
    else:  # the same arithmetic, written in place into one interleaved buffer
        grid = points.new_empty(B, D, height * width, 2)
        gx, gy = grid[..., 0], grid[..., 1]
        torch.div(points[:, 0], z, out=gx)
        torch.div(points[:, 1], z, out=gy)
        del points
        gx.div_(half_w).sub_(1.0)
        gy.div_(half_h).sub_(1.0)
        # z > eps bounds |u| and |v|, so only points behind the camera need moving out
        if torch.compiler.is_compiling() or not bool(in_front.all()):
            grid.masked_fill_(~in_front.unsqueeze(-1), _OUTSIDE)
    return grid.view(B, D, height, width, 2), in_front.view(B, D, height, width)


def inside_mask(grid: torch.Tensor, in_front: torch.Tensor) -> torch.Tensor:
    """``(B, D, H, W)`` bool: in front of the camera and inside the source image (``-1 <= g <= 1`` on both axes).

    Args:
        grid: ``(B, D, H, W, 2)`` from :func:`homography_grid`.
        in_front: ``(B, D, H, W)`` from :func:`homography_grid`.
    """
    return in_front & (grid.abs() <= 1.0 + 1e-6).all(dim=-1)


def relative_projection(src_proj: torch.Tensor, ref_proj: torch.Tensor) -> torch.Tensor:
    """``src_P @ inv(ref_P)``, ``(..., 4, 4)`` (no checks).

    Computed in the inputs' precision, exactly like the official code, so that official checkpoints
    reproduce their outputs to float rounding (a float64 inverse is more accurate but drifts further
    from the numbers the official models were trained and evaluated with). Never in half precision,
    also under autocast.
    """
    dtype = sampling_dtype(torch.promote_types(src_proj.dtype, ref_proj.dtype))
    with torch.autocast(src_proj.device.type, enabled=False):
        return torch.matmul(src_proj.to(dtype), torch.linalg.inv(ref_proj.to(dtype)))
