"""Plane-sweep homography warping of source features onto the reference view (paper Eqs. 1-2).

Convention:
    - Projection matrices are ``(B, 4, 4)``: ``P = pad(K) @ E`` at the features' resolution
      (:func:`mvsblocks.geometry.cameras.projection_matrices`), the CasMVSNet ``homo_warping`` convention.
    - A reference pixel ``(u, v)`` at depth ``d`` (camera z, scene units) maps to the source through
      ``src_P @ inv(ref_P) @ [u d, v d, d, 1]``.
    - Pixel centres sit at integer coordinates; sampling uses ``grid_sample(align_corners=True)`` with
      the matching normalisation ``2 u / (W - 1) - 1``.
    - Points at or behind the source camera (z <= ``eps``) are invalid: they sample zeros and never
      produce inf or NaN.
"""

from __future__ import annotations

from typing import NamedTuple, Optional

import torch
import torch.nn.functional as F
from kornia.geometry import create_meshgrid
from torch import nn

from mvsblocks._checks import (
    check_dim_size,
    check_floating,
    check_invertible,
    check_positive,
    check_shape,
)

__all__ = [
    "DifferentiableHomography",
    "HomographyWarpOutput",
    "homogeneous_pixels",
    "homography_grid",
    "homography_warp",
    "relative_projection",
]

_OUTSIDE = 3.0  # a normalised coordinate that samples only padding (at least one pixel beyond the border)


class HomographyWarpOutput(NamedTuple):
    """Result of :func:`homography_warp` with ``return_mask=True``.

    Attributes:
        warped: ``(B, C, D, H, W)`` source features on the reference grid (float32 for half inputs).
        mask: ``(B, D, H, W)`` bool, True where the point is in front of the source camera and its
            projection lies inside the source image (``0 <= u <= W-1``, ``0 <= v <= H-1``).
    """

    warped: torch.Tensor
    mask: torch.Tensor


def _grid_dtype(dtype: torch.dtype) -> torch.dtype:
    """The grid is computed in at least float32 (never in half precision, also under autocast)."""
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
    if points.requires_grad:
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


def _inside_mask(grid: torch.Tensor, in_front: torch.Tensor) -> torch.Tensor:
    """In front of the camera and inside the source image (``-1 <= g <= 1`` on both axes)."""
    return in_front & (grid.abs() <= 1.0 + 1e-6).all(dim=-1)


def _warp_unchecked(
    src_features: torch.Tensor,
    src_T_ref: torch.Tensor,
    depth_hypotheses: torch.Tensor,
    ref_size: tuple[int, int],
    return_mask: bool = False,
    hypotheses_grad: bool = False,
    align_corners: bool = True,
    eps: float = 1e-6,
    pixels: Optional[torch.Tensor] = None,
) -> HomographyWarpOutput:
    """:func:`homography_warp` without input validation; ``src_T_ref = src_P @ inv(ref_P)``."""
    B, C = src_features.shape[:2]
    src_size = (src_features.shape[-2], src_features.shape[-1])
    height, width = ref_size
    D = depth_hypotheses.shape[1]
    device_type = src_features.device.type
    grid_dtype = _grid_dtype(src_features.dtype)
    with (
        torch.set_grad_enabled(hypotheses_grad and torch.is_grad_enabled()),
        torch.autocast(device_type, enabled=False),
    ):
        grid, in_front = homography_grid(
            src_T_ref.to(grid_dtype), depth_hypotheses.to(grid_dtype), ref_size, src_size, eps, pixels
        )
        mask = _inside_mask(grid, in_front) if return_mask else None
    # Half-precision features are sampled (and returned) in float32: a half-precision grid is pixels
    # off at 1600 px, and the variance of half-precision features cancels catastrophically.
    with torch.autocast(device_type, enabled=False):
        warped = F.grid_sample(
            src_features.to(grid_dtype),
            grid.view(B, D * height, width, 2),
            mode="bilinear",
            padding_mode="zeros",
            align_corners=align_corners,
        )
    return HomographyWarpOutput(warped.view(B, C, D, height, width), mask)


def _validate_warp_inputs(
    src_features: torch.Tensor, src_proj: torch.Tensor, ref_proj: torch.Tensor, depth_hypotheses: torch.Tensor
) -> None:
    check_shape(src_features, "src_features", ["B", "C", "H", "W"])
    check_shape(src_proj, "src_proj", ["B", "4", "4"])
    check_shape(ref_proj, "ref_proj", ["B", "4", "4"])
    check_shape(depth_hypotheses, "depth_hypotheses", ["B", "D"], ["B", "D", "H", "W"])
    for name, tensor in (("src_features", src_features), ("src_proj", src_proj), ("ref_proj", ref_proj)):
        check_floating(tensor, name)
    check_floating(depth_hypotheses, "depth_hypotheses")
    B = src_features.shape[0]
    for name, tensor in (("src_proj", src_proj), ("ref_proj", ref_proj), ("depth_hypotheses", depth_hypotheses)):
        check_dim_size(tensor, name, 0, B, "B", "src_features")
    if src_features.shape[-1] < 2 or src_features.shape[-2] < 2:
        raise ValueError(f"`src_features` must be at least 2x2 pixels, got {tuple(src_features.shape)}")
    check_positive(depth_hypotheses.detach(), "depth_hypotheses")


def homography_warp(
    src_features: torch.Tensor,
    src_proj: torch.Tensor,
    ref_proj: torch.Tensor,
    depth_hypotheses: torch.Tensor,
    *,
    return_mask: bool = False,
    hypotheses_grad: bool = False,
    align_corners: bool = True,
    eps: float = 1e-6,
):
    """Warp source features onto the reference grid for every depth hypothesis.

    A drop-in for CasMVSNet's ``homo_warping(src_fea, src_proj, ref_proj, depth_values)``.

    Args:
        src_features: ``(B, C, H, W)`` source-view features.
        src_proj: ``(B, 4, 4)`` source projection matrix at the features' resolution.
        ref_proj: ``(B, 4, 4)`` reference projection matrix at the features' resolution.
        depth_hypotheses: ``(B, D)`` fronto-parallel planes shared by all pixels, or ``(B, D, H, W)``
            per-pixel hypotheses (their ``H, W`` define the reference grid).
        return_mask: also return the validity mask (in front of the source camera, inside the image).
        hypotheses_grad: let the gradient reach ``depth_hypotheses`` and the projection matrices
            through the sampling grid. By default the grid is built without gradient, like the
            official code; the gradient always reaches ``src_features``.
        align_corners: ``True`` (default) samples pixel centres at integer coordinates. ``False``
            reproduces the official code run under torch >= 1.3, which is off by half a pixel.
        eps: minimal source-camera depth of a valid point.

    Returns:
        ``warped (B, C, D, H, W)``, or :class:`HomographyWarpOutput` ``(warped, mask (B, D, H, W))``
        when ``return_mask`` is True.

    Convention:
        Projection matrices are ``pad(K) @ E`` with world→camera ``E``; depth is camera z; pixel
        centres are integers. Points at or behind the camera sample zeros (never inf/NaN). The
        sampling grid is computed in float32 (float64 for float64 features), also under autocast.

    Example:
        >>> from mvsblocks.geometry import projection_matrices
        >>> K = torch.tensor([[50.0, 0, 15.5], [0, 50, 11.5], [0, 0, 1]])
        >>> E_src = torch.eye(4); E_src[0, 3] = -0.1  # the source sits 0.1 to the right
        >>> ref_proj = projection_matrices(K, torch.eye(4))[None]
        >>> src_proj = projection_matrices(K, E_src)[None]
        >>> feats = torch.rand(1, 8, 24, 32)
        >>> homography_warp(feats, src_proj, ref_proj, torch.tensor([[1.0, 2.0, 4.0]])).shape
        torch.Size([1, 8, 3, 24, 32])
    """
    _validate_warp_inputs(src_features, src_proj, ref_proj, depth_hypotheses)
    check_invertible(ref_proj.detach(), "ref_proj")
    src_T_ref = relative_projection(src_proj, ref_proj)
    ref_size = tuple(depth_hypotheses.shape[-2:]) if depth_hypotheses.dim() == 4 else tuple(src_features.shape[-2:])
    out = _warp_unchecked(
        src_features, src_T_ref, depth_hypotheses, ref_size, return_mask, hypotheses_grad, align_corners, eps
    )
    return out if return_mask else out.warped


class DifferentiableHomography(nn.Module):
    """Module form of :func:`homography_warp`; it holds the settings and calls the function.

    Args:
        return_mask: return :class:`HomographyWarpOutput` with the validity mask.
        hypotheses_grad: let the gradient reach the hypotheses through the sampling grid.
        align_corners: integer pixel centres (default) or the official torch>=1.3 half-pixel behaviour.
        eps: minimal source-camera depth of a valid point.

    Shape:
        - src_features: ``(B, C, H, W)``; src_proj, ref_proj: ``(B, 4, 4)``
        - depth_hypotheses: ``(B, D)`` or ``(B, D, H, W)``
        - output: ``(B, C, D, H, W)``

    Example:
        >>> warp = DifferentiableHomography()
        >>> P = torch.eye(4)[None]
        >>> P[:, :3, :3] = torch.tensor([[50.0, 0, 15.5], [0, 50, 11.5], [0, 0, 1]])
        >>> x = torch.rand(1, 4, 24, 32)
        >>> torch.allclose(warp(x, P, P, torch.tensor([[1.0, 3.0]]))[:, :, 1], x, atol=1e-5)
        True
    """

    def __init__(
        self,
        return_mask: bool = False,
        hypotheses_grad: bool = False,
        align_corners: bool = True,
        eps: float = 1e-6,
    ) -> None:
        super().__init__()
        self.return_mask = return_mask
        self.hypotheses_grad = hypotheses_grad
        self.align_corners = align_corners
        self.eps = eps

    def forward(
        self,
        src_features: torch.Tensor,
        src_proj: torch.Tensor,
        ref_proj: torch.Tensor,
        depth_hypotheses: torch.Tensor,
    ):
        return homography_warp(
            src_features,
            src_proj,
            ref_proj,
            depth_hypotheses,
            return_mask=self.return_mask,
            hypotheses_grad=self.hypotheses_grad,
            align_corners=self.align_corners,
            eps=self.eps,
        )

    def extra_repr(self) -> str:
        return (
            f"return_mask={self.return_mask}, hypotheses_grad={self.hypotheses_grad}, "
            f"align_corners={self.align_corners}"
        )


def relative_projection(src_proj: torch.Tensor, ref_proj: torch.Tensor) -> torch.Tensor:
    """``src_P @ inv(ref_P)``, ``(..., 4, 4)`` (no checks).

    Computed in the inputs' precision, exactly like the official code, so that official checkpoints
    reproduce their outputs to float rounding (a float64 inverse is more accurate but drifts further
    from the numbers the official models were trained and evaluated with). Never in half precision,
    also under autocast.
    """
    dtype = _grid_dtype(torch.promote_types(src_proj.dtype, ref_proj.dtype))
    with torch.autocast(src_proj.device.type, enabled=False):
        return torch.matmul(src_proj.to(dtype), torch.linalg.inv(ref_proj.to(dtype)))
