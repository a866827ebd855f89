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

Cameras come as projection matrices or as :class:`mvsblocks.geometry.Cameras` of one view each
(``cameras.select_views([v])``), at the features' resolution.

Three functions, one return type each: :func:`homography_warp` (checked, the warped volume),
:func:`homography_warp_with_mask` (checked, the volume and its validity mask) and
:func:`warp_source_view` (unchecked, for loops that validated their inputs once, such as the cost volume);
:func:`sample_source_view` samples at a grid built beforehand
(:func:`mvsblocks.geometry.homography_grid.grid_from_maps`).
"""

from __future__ import annotations

from contextlib import nullcontext
from typing import NamedTuple, Optional, Union

import torch
import torch.nn.functional as F
from torch import nn

from mvsblocks.geometry.cameras import Cameras
from mvsblocks.geometry.homography_grid import homography_grid, inside_mask, relative_projection, sampling_dtype
from mvsblocks.validation import check_rules
from mvsblocks.validation.cameras import validate_sweep_inputs

__all__ = [
    "DifferentiableHomography",
    "HomographyWarpOutput",
    "homography_warp",
    "homography_warp_with_mask",
    "sample_source_view",
    "warp_source_view",
]

#: a camera argument of the warp: ``(B, 4, 4)`` projection matrices or :class:`Cameras` of one view
CameraLike = Union[torch.Tensor, Cameras]


def _projection(camera: CameraLike, name: str) -> torch.Tensor:
    """``(B, 4, 4)`` from a projection-matrix tensor or one view's :class:`Cameras` (others pass unchanged)."""
    if not isinstance(camera, Cameras):
        return camera
    if camera.num_views != 1:
        raise ValueError(
            f"`{name}` as Cameras must hold one view (B, 1, ...), got V={camera.num_views}; "
            "pick it with cameras.select_views([v])"
        )
    return camera.projection_matrices()[:, 0]


class HomographyWarpOutput(NamedTuple):
    """Result of :func:`homography_warp_with_mask`.

    Attributes:
        warped: ``(B, C, D, H, W)`` source features on the reference grid (float32 for half inputs).
        mask: ``(B, D, H, W)`` bool, True where the point is in front of the source camera and its
            projection lies inside the source image (``0 <= u <= W-1``, ``0 <= v <= H-1``).
    """

    warped: torch.Tensor
    mask: torch.Tensor


def _grid(src_features, src_T_ref, depth_hypotheses, ref_size, hypotheses_grad, eps, pixels, with_mask):
    src_size = (src_features.shape[-2], src_features.shape[-1])
    dtype = sampling_dtype(src_features.dtype)
    with nullcontext() if hypotheses_grad else torch.no_grad(), torch.autocast(src_features.device.type, enabled=False):
        grid, in_front = homography_grid(
            src_T_ref.to(dtype), depth_hypotheses.to(dtype), ref_size, src_size, eps, pixels
        )
        return grid, inside_mask(grid, in_front) if with_mask else None


def sample_source_view(src_features: torch.Tensor, grid: torch.Tensor, align_corners: bool = True) -> torch.Tensor:
    """Bilinear, zero-padded samples of ``src_features (B, C, H_src, W_src)`` at ``grid (B, D, H, W, 2)``
    (from :func:`mvsblocks.geometry.homography_grid.homography_grid`): ``(B, C, D, H, W)`` in the grid's dtype
    (no checks).

    Half-precision features are sampled (and returned) in float32: a half-precision grid is pixels off
    at 1600 px, and the variance of half-precision features cancels catastrophically. Never under autocast.
    """
    B, C = src_features.shape[:2]
    _, D, height, width, _ = grid.shape
    with torch.autocast(src_features.device.type, enabled=False):
        warped = F.grid_sample(
            src_features.to(grid.dtype),
            grid.view(B, D * height, width, 2),
            mode="bilinear",
            padding_mode="zeros",
            align_corners=align_corners,
        )
    return warped.view(B, C, D, height, width)


def warp_source_view(
    src_features: torch.Tensor,
    src_T_ref: torch.Tensor,
    depth_hypotheses: torch.Tensor,
    ref_size: tuple[int, int],
    *,
    hypotheses_grad: bool = False,
    align_corners: bool = True,
    eps: float = 1e-6,
    pixels: Optional[torch.Tensor] = None,
) -> torch.Tensor:
    """:func:`homography_warp` from a precomputed ``src_T_ref = src_P @ inv(ref_P)``, without input checks.

    Args:
        src_features: ``(B, C, H_src, W_src)``.
        src_T_ref: ``(B, 4, 4)``, e.g. from :func:`mvsblocks.geometry.homography_grid.relative_projection`.
        depth_hypotheses: ``(B, D)`` or ``(B, D, H, W)``.
        ref_size: the reference grid ``(H, W)``.
        hypotheses_grad, align_corners, eps: as for :func:`homography_warp`.
        pixels: :func:`mvsblocks.geometry.homography_grid.homogeneous_pixels` of ``ref_size``, to reuse across calls.

    Returns:
        ``(B, C, D, H, W)``.
    """
    grid, _ = _grid(src_features, src_T_ref, depth_hypotheses, ref_size, hypotheses_grad, eps, pixels, False)
    return sample_source_view(src_features, grid, align_corners)


def _validate_warp_inputs(
    src_features: torch.Tensor, src_proj: CameraLike, ref_proj: CameraLike, depth_hypotheses: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """The checks every public warp runs (:func:`mvsblocks.geometry.validate_sweep_inputs`, one sync);
    returns the two ``(B, 4, 4)`` projection matrices."""
    src_proj, ref_proj = _projection(src_proj, "src_proj"), _projection(ref_proj, "ref_proj")
    rules = validate_sweep_inputs(
        ("src_features", src_features),
        {"src_proj": src_proj, "ref_proj": ref_proj},
        ("depth_hypotheses", depth_hypotheses),
        views=False,
    )
    check_rules(rules)
    return src_proj, ref_proj


def _ref_size(src_features: torch.Tensor, depth_hypotheses: torch.Tensor) -> tuple[int, int]:
    shape = depth_hypotheses.shape if depth_hypotheses.dim() == 4 else src_features.shape
    return (shape[-2], shape[-1])


def homography_warp(
    src_features: torch.Tensor,
    src_proj: CameraLike,
    ref_proj: CameraLike,
    depth_hypotheses: torch.Tensor,
    *,
    hypotheses_grad: bool = False,
    align_corners: bool = True,
    eps: float = 1e-6,
) -> torch.Tensor:
    """Warp source features onto the reference grid for every depth hypothesis.

    A drop-in for CasMVSNet's ``homo_warping(src_fea, src_proj, ref_proj, depth_values)``.

    Args:
        src_features: ``(B, C, H, W)`` source-view features.
        src_proj: ``(B, 4, 4)`` source projection matrix at the features' resolution, or the source's
            :class:`~mvsblocks.geometry.Cameras` (one view, ``(B, 1, ...)``) at that resolution.
        ref_proj: the reference's, in either form.
        depth_hypotheses: ``(B, D)`` fronto-parallel planes shared by all pixels, or ``(B, D, H, W)``
            per-pixel hypotheses (their ``H, W`` define the reference grid).
        hypotheses_grad: let the gradient reach ``depth_hypotheses`` and the projection matrices
            through the sampling grid. By default the grid is built without gradient, like the
            official code; the gradient always reaches ``src_features``.
        align_corners: ``True`` (default) samples pixel centres at integer coordinates. ``False``
            reproduces the official code run under torch >= 1.3, which is off by half a pixel.
        eps: minimal source-camera depth of a valid point.

    Returns:
        ``warped (B, C, D, H, W)``.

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
        >>> from mvsblocks.geometry import Cameras
        >>> cams = Cameras(K.expand(1, 2, 3, 3), torch.stack([torch.eye(4), E_src])[None])  # [reference, source]
        >>> warped = homography_warp(feats, cams.select_views([1]), cams.select_views([0]), torch.tensor([[2.0]]))
        >>> torch.equal(warped, homography_warp(feats, src_proj, ref_proj, torch.tensor([[2.0]])))
        True
    """
    src_proj, ref_proj = _validate_warp_inputs(src_features, src_proj, ref_proj, depth_hypotheses)
    src_T_ref = relative_projection(src_proj, ref_proj)
    return warp_source_view(
        src_features,
        src_T_ref,
        depth_hypotheses,
        _ref_size(src_features, depth_hypotheses),
        hypotheses_grad=hypotheses_grad,
        align_corners=align_corners,
        eps=eps,
    )


def homography_warp_with_mask(
    src_features: torch.Tensor,
    src_proj: CameraLike,
    ref_proj: CameraLike,
    depth_hypotheses: torch.Tensor,
    *,
    hypotheses_grad: bool = False,
    align_corners: bool = True,
    eps: float = 1e-6,
) -> HomographyWarpOutput:
    """:func:`homography_warp` and the validity mask of every warped sample.

    Args:
        src_features, src_proj, ref_proj, depth_hypotheses, hypotheses_grad, align_corners, eps: as for
            :func:`homography_warp`.

    Returns:
        :class:`HomographyWarpOutput` ``(warped (B, C, D, H, W), mask (B, D, H, W))``.

    Example:
        >>> P = torch.eye(4)[None]
        >>> P[:, :3, :3] = torch.tensor([[50.0, 0, 15.5], [0, 50, 11.5], [0, 0, 1]])
        >>> out = homography_warp_with_mask(torch.rand(1, 4, 24, 32), P, P, torch.tensor([[1.0, 3.0]]))
        >>> out.warped.shape, bool(out.mask.all())
        (torch.Size([1, 4, 2, 24, 32]), True)
    """
    src_proj, ref_proj = _validate_warp_inputs(src_features, src_proj, ref_proj, depth_hypotheses)
    src_T_ref = relative_projection(src_proj, ref_proj)
    ref_size = _ref_size(src_features, depth_hypotheses)
    grid, mask = _grid(src_features, src_T_ref, depth_hypotheses, ref_size, hypotheses_grad, eps, None, True)
    return HomographyWarpOutput(sample_source_view(src_features, grid, align_corners), mask)


class DifferentiableHomography(nn.Module):
    """Module form of :func:`homography_warp`; it holds the settings and calls the function.

    Args (keyword-only):
        hypotheses_grad: let the gradient reach the hypotheses through the sampling grid.
        align_corners: integer pixel centres (default) or the official torch>=1.3 half-pixel behaviour.
        eps: minimal source-camera depth of a valid point.

    Shape:
        - src_features: ``(B, C, H, W)``; src_proj, ref_proj: ``(B, 4, 4)`` or one view's ``Cameras``
        - depth_hypotheses: ``(B, D)`` or ``(B, D, H, W)``
        - output: ``(B, C, D, H, W)``; :meth:`with_mask` also gives the mask ``(B, D, H, W)``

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
        *,
        hypotheses_grad: bool = False,
        align_corners: bool = True,
        eps: float = 1e-6,
    ) -> None:
        super().__init__()
        self.hypotheses_grad = hypotheses_grad
        self.align_corners = align_corners
        self.eps = eps

    def _settings(self) -> dict:
        return {"hypotheses_grad": self.hypotheses_grad, "align_corners": self.align_corners, "eps": self.eps}

    def forward(
        self, src_features: torch.Tensor, src_proj: CameraLike, ref_proj: CameraLike, depth_hypotheses: torch.Tensor
    ) -> torch.Tensor:
        return homography_warp(src_features, src_proj, ref_proj, depth_hypotheses, **self._settings())

    def with_mask(
        self, src_features: torch.Tensor, src_proj: CameraLike, ref_proj: CameraLike, depth_hypotheses: torch.Tensor
    ) -> HomographyWarpOutput:
        """The warped volume and its validity mask (:func:`homography_warp_with_mask`)."""
        return homography_warp_with_mask(src_features, src_proj, ref_proj, depth_hypotheses, **self._settings())

    def extra_repr(self) -> str:
        return f"hypotheses_grad={self.hypotheses_grad}, align_corners={self.align_corners}"
