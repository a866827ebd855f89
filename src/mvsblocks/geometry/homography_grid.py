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

Every depth's grid comes from per-view maps (:class:`GridMaps`, computed once per view): with
``M, t`` the rotation and translation blocks of ``src_T_ref`` and ``p = [u, v, 1]`` the source point is
``(M p) d + t``, affine in depth. Each depth then costs, per component, a multiply and an add on
contiguous planes, one divide per coordinate and the normalisation, and one pass that writes the
interleaved grid and moves points behind the camera out (no host synchronisation). The operation
order and its rounding are the official ones, so grids are bitwise the official grids: official
checkpoints reproduce their golden outputs, whose last stages amplify a grid ulp (a fused multiply-add
or a normalisation folded into the maps is more accurate but moves their outputs by 2e-4).
"""

from __future__ import annotations

from typing import NamedTuple, Optional

import torch
from kornia.geometry import create_meshgrid

__all__ = [
    "GridMaps",
    "grid_from_maps",
    "homogeneous_pixels",
    "homography_grid",
    "homography_grid_maps",
    "inside_mask",
    "relative_projection",
]

_OUTSIDE = 3.0  # a normalised coordinate that samples only padding (at least one pixel beyond the border)


def sampling_dtype(dtype: torch.dtype) -> torch.dtype:
    """The dtype grids and sampled features are computed in: float64 for float64, else float32 (never half).

    Internal (not in ``__all__``); importable here for the model and the classical baselines.
    """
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


class GridMaps(NamedTuple):
    """The sampling grid of one source view as a function of depth.

    The source point of reference pixel ``k`` at depth ``d`` is ``h = rays[:, :, k] d + translation``;
    its grid coordinates are ``(h_x / h_z / half_w - 1, h_y / h_z / half_h - 1)``.

    Attributes:
        rays: ``(B, 3, H*W)``, ``M p`` of every reference pixel.
        translation: ``(B, 3, 1)``, ``t``.
        ref_size: the reference grid ``(H, W)``.
        half_size: ``((W_src - 1) / 2, (H_src - 1) / 2)``.
    """

    rays: torch.Tensor
    translation: torch.Tensor
    ref_size: tuple[int, int]
    half_size: tuple[float, float]


def homography_grid_maps(
    src_T_ref: torch.Tensor,
    ref_size: tuple[int, int],
    src_size: tuple[int, int],
    pixels: Optional[torch.Tensor] = None,
) -> GridMaps:
    """The :class:`GridMaps` of ``src_T_ref (B, 4, 4)`` for a reference grid ``(H, W)`` and a source image
    ``(H_src, W_src)`` (no input checks), in ``src_T_ref``'s dtype; differentiable, never under autocast.

    ``pixels`` (:func:`homogeneous_pixels` of ``ref_size``) may be passed to reuse them across calls.
    """
    if pixels is None:
        pixels = homogeneous_pixels(ref_size, src_T_ref.device, src_T_ref.dtype)
    with torch.autocast(src_T_ref.device.type, enabled=False):
        rays = torch.matmul(src_T_ref[:, :3, :3], pixels.to(src_T_ref.dtype))  # (B, 3, HW), as officially
    half_size = ((src_size[1] - 1) / 2, (src_size[0] - 1) / 2)
    return GridMaps(rays, src_T_ref[:, :3, 3:], (int(ref_size[0]), int(ref_size[1])), half_size)


def grid_from_maps(
    maps: GridMaps, depth_hypotheses: torch.Tensor, eps: float = 1e-6
) -> tuple[torch.Tensor, torch.Tensor]:
    """The grid and in-front mask of ``depth_hypotheses`` (``(B, D)`` or ``(B, D, H, W)``) from
    :class:`GridMaps` (see :func:`homography_grid`), in the maps' dtype.

    When neither the maps nor the hypotheses need a gradient (always under ``torch.no_grad``) it is computed in
    place, in contiguous planes, and written into the interleaved grid by the pass that also moves the
    points behind the camera out; otherwise (and while compiling) out of place, differentiably, and
    clamped to ``[-3, 3]``. Both give the same bits inside that range (and sample the same outside it).
    """
    rays, translation, (height, width), (half_w, half_h) = maps
    B, D = depth_hypotheses.shape[0], depth_hypotheses.shape[1]
    depth = _compact(depth_hypotheses).to(rays.dtype).reshape(B, 1, D, -1)  # (B, 1, D, HW or 1)
    # under no_grad nothing computed here requires a gradient, so the tensors alone decide
    needs_grad = rays.requires_grad or translation.requires_grad or depth.requires_grad
    if needs_grad or torch.compiler.is_compiling():  # compiled graphs fuse this themselves
        # the official order: scale the rays by depth, translate, divide, normalise
        points = rays.unsqueeze(2) * depth + translation.unsqueeze(-1)  # (B, 3, D, HW)
        in_front = points[:, 2] > eps
        z = torch.where(in_front, points[:, 2], torch.ones_like(points[:, 2]))
        grid = torch.stack([points[:, 0] / z / half_w - 1.0, points[:, 1] / z / half_h - 1.0], dim=-1)
        grid = torch.where(in_front[..., None], grid, torch.full_like(grid, _OUTSIDE)).clamp(-_OUTSIDE, _OUTSIDE)
        return grid.view(B, D, height, width, 2), in_front.view(B, D, height, width)
    depth = depth[:, 0]  # (B, D, HW or 1)
    z = torch.mul(rays[:, 2:], depth).add_(translation[:, 2:])  # (B, D, HW)
    in_front = z > eps
    grid = rays.new_empty(B, D, height * width, 2)
    outside = rays.new_full((), _OUTSIDE)
    coordinate = torch.empty_like(z)  # one contiguous plane, reused by both axes
    for axis, half in ((0, half_w), (1, half_h)):
        torch.mul(rays[:, axis : axis + 1], depth, out=coordinate).add_(translation[:, axis : axis + 1])
        coordinate.div_(z).div_(half).sub_(1.0)
        # the only interleaved write; z > eps bounds |u| and |v|, so only points behind the camera move out
        torch.where(in_front, coordinate, outside, out=grid[..., axis])
    return grid.view(B, D, height, width, 2), in_front.view(B, D, height, width)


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
        ``(B, D, H, W)``, in ``src_T_ref``'s dtype.

    Convention:
        ``grid = (u / ((W_src - 1) / 2) - 1, v / ((H_src - 1) / 2) - 1)`` with ``(u, v)`` the source pixel:
        :func:`grid_from_maps` of :func:`homography_grid_maps`.
    """
    maps = homography_grid_maps(src_T_ref, ref_size, src_size, pixels)
    return grid_from_maps(maps, depth_hypotheses, eps)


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
