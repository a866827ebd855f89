"""Multi-view cost volumes: warp every source view onto the reference and aggregate.

Convention:
    ``features (B, V, C, H, W)`` with view 0 the reference, ``proj (B, V, 4, 4)`` projection matrices
    ``pad(K) @ E`` at the features' resolution, hypotheses ``(B, D)`` or ``(B, D, H, W)``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import NamedTuple, Optional

import torch
from torch import nn

from mvsblocks._checks import (
    check_choice,
    check_dim_size,
    check_floating,
    check_invertible,
    check_positive,
    check_positive_int,
    check_shape,
)
from mvsblocks.cost.aggregation import groupwise_correlation, variance_aggregation
from mvsblocks.geometry.homography import _warp_unchecked, homogeneous_pixels, relative_projection

__all__ = ["AGGREGATIONS", "CostVolume", "cost_volume"]

AGGREGATIONS = ("variance", "groupwise_correlation")

# Inference builds the volume in depth chunks of about this many elements (sum/square/warp temporaries).
_CHUNK_ELEMENTS = 1 << 23


def _depth_chunk(B: int, C: int, D: int, H: int, W: int, depth_chunk: Optional[int]) -> int:
    if depth_chunk is not None:
        return max(1, min(int(depth_chunk), D))
    per_plane = B * C * H * W
    return max(1, min(D, max(math.ceil(D / 8), _CHUNK_ELEMENTS // max(per_plane, 1))))


def _validate_cost_inputs(
    features: torch.Tensor, proj: torch.Tensor, hypotheses: torch.Tensor, aggregation: str, groups: Optional[int]
) -> None:
    check_shape(features, "features", ["B", "V", "C", "H", "W"])
    check_shape(proj, "proj", ["B", "V", "4", "4"])
    check_shape(hypotheses, "hypotheses", ["B", "D"], ["B", "D", "H", "W"])
    check_floating(features, "features")
    check_floating(proj, "proj")
    check_floating(hypotheses, "hypotheses")
    B, V = features.shape[:2]
    if V < 2:
        raise ValueError(f"`features` must hold V >= 2 views (reference + sources), got V={V}")
    check_dim_size(proj, "proj", 0, B, "B", "features")
    check_dim_size(proj, "proj", 1, V, "V", "features")
    check_dim_size(hypotheses, "hypotheses", 0, B, "B", "features")
    if hypotheses.dim() == 4 and tuple(hypotheses.shape[-2:]) != tuple(features.shape[-2:]):
        raise ValueError(
            f"`hypotheses` (B, D, H, W)={tuple(hypotheses.shape)} must match the feature size "
            f"(H, W)={tuple(features.shape[-2:])}"
        )
    check_positive(hypotheses.detach(), "hypotheses")
    check_invertible(proj[:, 0].detach(), "proj[:, 0]")
    check_choice(aggregation, "aggregation", AGGREGATIONS)
    if aggregation == "groupwise_correlation":
        check_positive_int(groups, "groups")
        if features.shape[2] % groups:
            raise ValueError(f"`groups`={groups} must divide the channel count C={features.shape[2]}")


def _warped_views(
    features: torch.Tensor,
    src_T_ref: torch.Tensor,
    hypotheses: torch.Tensor,
    align_corners: bool,
    pixels: torch.Tensor,
) -> Iterator[torch.Tensor]:
    """Yield the warped volume of each source view in turn (only one is alive at a time)."""
    ref_size = (features.shape[-2], features.shape[-1])
    for view in range(1, features.shape[1]):
        yield _warp_unchecked(
            features[:, view], src_T_ref[:, view], hypotheses, ref_size, align_corners=align_corners, pixels=pixels
        ).warped


class _Prepared(NamedTuple):
    """What every depth chunk of one cost volume shares, computed once per call."""

    features: torch.Tensor
    src_T_ref: torch.Tensor  # noqa: N815 (B, V, 4, 4), the frame-naming convention
    ref: torch.Tensor  # (B, C, 1, H, W): broadcast over depth, never repeated
    ref_square: Optional[torch.Tensor]  # ref * ref for the in-place variance, else None
    pixels: torch.Tensor  # (1, 3, H*W)
    aggregation: str
    groups: Optional[int]
    align_corners: bool


def _prepare(
    features: torch.Tensor, proj: torch.Tensor, aggregation: str, groups: Optional[int], align_corners: bool
) -> _Prepared:
    src_T_ref = relative_projection(proj, proj[:, :1])
    ref = features[:, 0, :, None].to(torch.promote_types(features.dtype, torch.float32))
    ref_square = ref * ref if aggregation == "variance" and not torch.is_grad_enabled() else None
    pixels = homogeneous_pixels(tuple(features.shape[-2:]), features.device, src_T_ref.dtype)
    return _Prepared(features, src_T_ref, ref, ref_square, pixels, aggregation, groups, align_corners)


def _aggregate(prep: _Prepared, hypotheses: torch.Tensor, out: Optional[torch.Tensor], inplace: bool) -> torch.Tensor:
    views = _warped_views(prep.features, prep.src_T_ref, hypotheses, prep.align_corners, prep.pixels)
    V = prep.features.shape[1]
    if prep.aggregation == "variance":
        return variance_aggregation(prep.ref, views, V, out=out, inplace=inplace, ref_square=prep.ref_square)
    return groupwise_correlation(prep.ref, views, V, prep.groups, out=out, inplace=inplace)


def _fill(prep: _Prepared, hypotheses: torch.Tensor, out: torch.Tensor, depth_chunk: Optional[int]) -> torch.Tensor:
    """Write the volume of ``hypotheses`` into ``out`` chunk by chunk, in place (autograd off)."""
    B, _, C, H, W = prep.features.shape
    D = hypotheses.shape[1]
    step = _depth_chunk(B, C, D, H, W, depth_chunk)
    for start in range(0, D, step):
        stop = min(start + step, D)
        _aggregate(prep, hypotheses[:, start:stop], out[:, :, start:stop], inplace=True)
    return out


def _cost_volume_unchecked(
    features: torch.Tensor,
    proj: torch.Tensor,
    hypotheses: torch.Tensor,
    aggregation: str = "variance",
    groups: Optional[int] = None,
    depth_chunk: Optional[int] = None,
    align_corners: bool = True,
) -> torch.Tensor:
    """:func:`cost_volume` without input validation."""
    prep = _prepare(features, proj, aggregation, groups, align_corners)
    if torch.is_grad_enabled():
        return _aggregate(prep, hypotheses, None, inplace=False)
    B, _, C, H, W = features.shape
    out_channels = C if aggregation == "variance" else groups
    out = torch.empty(B, out_channels, hypotheses.shape[1], H, W, dtype=prep.ref.dtype, device=features.device)
    return _fill(prep, hypotheses, out, depth_chunk)


def cost_volume(
    features: torch.Tensor,
    proj: torch.Tensor,
    hypotheses: torch.Tensor,
    aggregation: str = "variance",
    groups: Optional[int] = None,
    depth_chunk: Optional[int] = None,
    align_corners: bool = True,
) -> torch.Tensor:
    """Build the cost volume of a reference view against ``V - 1`` source views.

    Source views are warped (:func:`mvsblocks.geometry.homography_warp`) and aggregated one at a time.
    When autograd is off the volume is built in place, in depth chunks, straight into the output
    buffer; when it is on, everything is out-of-place and differentiable with respect to ``features``.

    Args:
        features: ``(B, V, C, H, W)``; view 0 is the reference.
        proj: ``(B, V, 4, 4)`` projection matrices at the features' resolution.
        hypotheses: ``(B, D)`` planes or ``(B, D, H, W)`` per-pixel depth hypotheses.
        aggregation: ``"variance"`` (the paper's default) or ``"groupwise_correlation"``.
        groups: ``G`` for group-wise correlation; must divide ``C``.
        depth_chunk: hypotheses per chunk in inference (default: automatic, about 1/8 of ``D``).
        align_corners: see :func:`mvsblocks.geometry.homography_warp`.

    Returns:
        ``(B, C, D, H, W)`` for variance, ``(B, G, D, H, W)`` for group-wise correlation (float32
        for half-precision features).

    Example:
        >>> P = torch.eye(4).repeat(1, 3, 1, 1)
        >>> P[..., :3, :3] = torch.tensor([[40.0, 0, 15.5], [0, 40, 11.5], [0, 0, 1]])
        >>> feats = torch.rand(1, 1, 8, 24, 32).expand(1, 3, 8, 24, 32)  # identical views
        >>> cost_volume(feats, P, torch.tensor([[1.0, 2.0]])).abs().max().item() < 1e-6
        True
    """
    _validate_cost_inputs(features, proj, hypotheses, aggregation, groups)
    return _cost_volume_unchecked(features, proj, hypotheses, aggregation, groups, depth_chunk, align_corners)


class CostVolume(nn.Module):
    """Module form of :func:`cost_volume`; holds the aggregation settings.

    Args:
        aggregation: ``"variance"`` or ``"groupwise_correlation"``.
        groups: number of groups ``G`` for group-wise correlation.
        depth_chunk: hypotheses per chunk in inference (``None``: automatic).
        align_corners: integer pixel centres (default).

    Shape:
        - features: ``(B, V, C, H, W)``, proj: ``(B, V, 4, 4)``, hypotheses: ``(B, D)`` or ``(B, D, H, W)``
        - output: ``(B, C, D, H, W)`` or ``(B, G, D, H, W)``

    Example:
        >>> cv = CostVolume("groupwise_correlation", groups=4)
        >>> P = torch.eye(4).repeat(2, 3, 1, 1)
        >>> P[..., :3, :3] = torch.tensor([[40.0, 0, 15.5], [0, 40, 11.5], [0, 0, 1]])
        >>> cv(torch.rand(2, 3, 8, 24, 32), P, torch.rand(2, 5) + 1).shape
        torch.Size([2, 4, 5, 24, 32])
    """

    def __init__(
        self,
        aggregation: str = "variance",
        groups: Optional[int] = None,
        depth_chunk: Optional[int] = None,
        align_corners: bool = True,
    ) -> None:
        super().__init__()
        check_choice(aggregation, "aggregation", AGGREGATIONS)
        if aggregation == "groupwise_correlation":
            check_positive_int(groups, "groups")
        self.aggregation = aggregation
        self.groups = groups
        self.depth_chunk = depth_chunk
        self.align_corners = align_corners

    def out_channels(self, in_channels: int) -> int:
        """Channels of the cost volume built from ``in_channels``-channel features."""
        return in_channels if self.aggregation == "variance" else int(self.groups)

    def forward(self, features: torch.Tensor, proj: torch.Tensor, hypotheses: torch.Tensor) -> torch.Tensor:
        return cost_volume(
            features, proj, hypotheses, self.aggregation, self.groups, self.depth_chunk, self.align_corners
        )

    def extra_repr(self) -> str:
        extra = f", groups={self.groups}" if self.aggregation != "variance" else ""
        return f"aggregation={self.aggregation!r}{extra}"
