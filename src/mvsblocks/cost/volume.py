"""Multi-view cost volumes (functional): warp every source view onto the reference and aggregate.

Convention:
    ``features (B, V, C, H, W)`` with view 0 the reference, ``proj (B, V, 4, 4)`` projection matrices
    ``pad(K) @ E`` at the features' resolution, hypotheses ``(B, D)`` or ``(B, D, H, W)``.

Paths: without autograd (or when the features need no gradient) the volume is built in place in depth
chunks; in training the variance is :func:`mvsblocks.cost.variance_function.variance_cost_volume_autograd` (in place,
with a hand-written backward) and group-wise correlation is out of place. The grids
(:mod:`mvsblocks.geometry.homography_grid`, from maps computed once per call) never get a gradient.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import NamedTuple, Optional

import torch

from mvsblocks.cost.aggregation import groupwise_correlation, variance_aggregation, visible_variance_aggregation
from mvsblocks.cost.chunking import chunk_volumes_per_plane, depth_chunk_size
from mvsblocks.cost.inputs import ProjectionLike, as_projection_matrices, check_groups
from mvsblocks.cost.native.variance_function import native_variance_autograd
from mvsblocks.cost.native.warp_variance import (
    NATIVE_AGGREGATIONS,
    NativeVarianceInputs,
    channels_last_planes,
    native_warp_available,
    warp_variance_,
)
from mvsblocks.cost.variance_function import variance_cost_volume_autograd
from mvsblocks.cost.weighted_variance import view_weighted_variance_aggregation
from mvsblocks.geometry.homography import sample_source_view
from mvsblocks.geometry.homography_grid import (
    GridMaps,
    grid_from_maps,
    homogeneous_pixels,
    homography_grid_maps,
    inside_mask,
    relative_projection,
    sampling_dtype,
)
from mvsblocks.validation import check_choice, check_rules
from mvsblocks.validation.cameras import validate_sweep_inputs

__all__ = ["AGGREGATIONS", "PER_CHANNEL_AGGREGATIONS", "cost_volume"]

AGGREGATIONS = ("variance", "groupwise_correlation", "visible_variance", "view_weighted_variance")

#: the aggregations whose volume has the features' ``C`` channels (the others have ``G``)
PER_CHANNEL_AGGREGATIONS = ("variance", "visible_variance", "view_weighted_variance")


def validate_cost_inputs(
    features: torch.Tensor,
    proj: torch.Tensor,
    hypotheses: torch.Tensor,
    aggregation: str,
    groups: Optional[int],
) -> None:
    """Raise a clear error for inputs :func:`cost_volume` cannot take.

    Shapes, dtypes, sizes and settings are always checked, with the warp's rules
    (:func:`mvsblocks.validation.cameras.validate_sweep_inputs`); while the value checks are on
    (:func:`mvsblocks.validation.set_checks`) the hypotheses must also be finite and positive and every
    view's projection finite and invertible with the last row ``[0, 0, 0, 1]`` (one device synchronisation).
    """
    rules = validate_sweep_inputs(("features", features), {"proj": proj}, ("hypotheses", hypotheses), views=True)
    if features.shape[1] < 2:
        raise ValueError(f"`features` must hold V >= 2 views (reference + sources), got V={features.shape[1]}")
    if hypotheses.dim() == 4 and tuple(hypotheses.shape[-2:]) != tuple(features.shape[-2:]):
        raise ValueError(
            f"`hypotheses` (B, D, H, W)={tuple(hypotheses.shape)} must match the feature size "
            f"(H, W)={tuple(features.shape[-2:])}"
        )
    check_choice(aggregation, "aggregation", AGGREGATIONS)
    check_groups(aggregation, groups)
    if aggregation == "groupwise_correlation" and features.shape[2] % groups:
        raise ValueError(f"`groups`={groups} must divide the channel count C={features.shape[2]}")
    check_rules(rules)


class PreparedCostVolume(NamedTuple):
    """What every depth chunk (or streamed window) of one cost volume shares, computed once per call.

    Made by :func:`prepare_cost_volume`; :meth:`aggregate` builds the volume of any subset of
    hypotheses, so callers can build it whole, in depth chunks, or a few planes at a time.

    Attributes:
        features: ``(B, V, C, H, W)``.
        src_T_ref: ``(B, V, 4, 4)``, ``src_P @ inv(ref_P)`` per view.
        ref: ``(B, C, 1, H, W)``, the reference broadcast over depth (never repeated).
        ref_square: ``ref * ref`` for the in-place variances (autograd off), else ``None``.
        pixels: ``(1, 3, H*W)`` homogeneous reference pixels.
        aggregation: one of :data:`AGGREGATIONS`.
        groups: ``G`` of the group-wise correlation.
        align_corners: the warp's pixel-centre convention.
        maps: the :class:`mvsblocks.geometry.homography_grid.GridMaps` of each source view (``V - 1``),
            without gradient, computed once for every chunk (recomputed per call when empty).
        native: the one-pass kernel's inputs (:mod:`mvsblocks.cost.native.warp_variance`) when it builds the
            variance in place, else ``None``.
    """

    features: torch.Tensor
    src_T_ref: torch.Tensor  # noqa: N815 - the frame-naming convention
    ref: torch.Tensor
    ref_square: Optional[torch.Tensor]
    pixels: torch.Tensor
    aggregation: str
    groups: Optional[int]
    align_corners: bool
    maps: tuple[GridMaps, ...] = ()
    native: Optional[NativeVarianceInputs] = None

    @property
    def out_channels(self) -> int:
        """``C`` for the variances, ``G`` for group-wise correlation."""
        return self.features.shape[2] if self.aggregation in PER_CHANNEL_AGGREGATIONS else int(self.groups)

    @property
    def dtype(self) -> torch.dtype:
        """The volume's dtype (float32 for half-precision features)."""
        return self.ref.dtype

    @property
    def differentiable(self) -> bool:
        """Whether the volume is built for autograd now (autograd on and features that need a gradient)."""
        return torch.is_grad_enabled() and self.features.requires_grad

    def grids_in_front(self, hypotheses: torch.Tensor) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        """Yield the grid ``(B, D', H, W, 2)`` and in-front mask ``(B, D', H, W)`` of each source view (no gradient)."""
        for maps in self.maps or _source_maps(self.features, self.src_T_ref, self.pixels):
            with torch.no_grad():  # never around the yield: the consumer keeps its own grad mode
                pair = grid_from_maps(maps, hypotheses)
            yield pair

    def grids(self, hypotheses: torch.Tensor) -> Iterator[torch.Tensor]:
        """Yield the sampling grid ``(B, D', H, W, 2)`` of each source view in turn (no gradient)."""
        for grid, _ in self.grids_in_front(hypotheses):
            yield grid

    def _warped_views(self, hypotheses: torch.Tensor) -> Iterator[torch.Tensor]:
        """Yield the warped volume of each source view in turn (only one is alive at a time)."""
        for view, grid in enumerate(self.grids(hypotheses), start=1):
            yield sample_source_view(self.features[:, view], grid, self.align_corners)

    def seen_warped_views(self, hypotheses: torch.Tensor) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        """Yield ``(warped volume (B, C, D, H, W), seen (B, 1, D, H, W))`` of each source view in turn.

        What the visible-view aggregators (``visible_variance_aggregation``, ``view_weighted_variance_aggregation``)
        take as their ``views``; ``seen`` is where the sample lies in front of the source camera and inside its
        image. Only one view's volume is alive at a time unless the caller keeps them.
        """
        for view, (grid, in_front) in enumerate(self.grids_in_front(hypotheses), start=1):
            seen = inside_mask(grid, in_front)[:, None]
            yield sample_source_view(self.features[:, view], grid, self.align_corners), seen

    def _variance_autograd(self, hypotheses: torch.Tensor, memory_format: torch.memory_format) -> torch.Tensor:
        if self.native is not None:
            volume = native_variance_autograd(self.features, self.native, hypotheses)  # float32, channels-last
            return volume.contiguous(memory_format=memory_format)
        sources = [self.features[:, view] for view in range(1, self.features.shape[1])]
        grids = list(self.grids(hypotheses))
        return variance_cost_volume_autograd(self.features[:, 0], sources, grids, self.align_corners, memory_format)

    def _uses_function(self) -> bool:
        # compiled graphs differentiate the out-of-place formula themselves
        return self.aggregation == "variance" and self.differentiable and not torch.compiler.is_compiling()

    def aggregate(
        self, hypotheses: torch.Tensor, out: Optional[torch.Tensor] = None, inplace: bool = False
    ) -> torch.Tensor:
        """The volume ``(B, C|G, D', H, W)`` of ``hypotheses (B, D')`` or ``(B, D', H, W)``, written into
        ``out`` when given (``inplace`` needs autograd off). In training the variance is
        :func:`mvsblocks.cost.variance_function.variance_cost_volume_autograd`."""
        if not inplace and self._uses_function():
            volume = self._variance_autograd(hypotheses, torch.contiguous_format)
            return out.copy_(volume) if out is not None else volume
        views = self._warped_views(hypotheses)
        V = self.features.shape[1]
        if self.aggregation == "variance":
            return variance_aggregation(self.ref, views, V, out=out, inplace=inplace, ref_square=self.ref_square)
        if self.aggregation == "visible_variance":
            seen_views = self.seen_warped_views(hypotheses)
            return visible_variance_aggregation(self.ref, seen_views, V, out, inplace, self.ref_square)
        if self.aggregation == "view_weighted_variance":
            seen_views = self.seen_warped_views(hypotheses)
            return view_weighted_variance_aggregation(self.ref, seen_views, V, out, self.ref_square)
        return groupwise_correlation(self.ref, views, V, self.groups, out=out, inplace=inplace)

    def fill_(self, hypotheses: torch.Tensor, out: torch.Tensor, depth_chunk: Optional[int] = None) -> torch.Tensor:
        """Write the volume of ``hypotheses`` into ``out`` (any layout) chunk by chunk, in place (autograd off).

        With the one-pass kernel (:attr:`native`) and channels-last planes in ``out`` it is one call."""
        B, _, C, H, W = self.features.shape
        if self.native is not None and channels_last_planes(out):
            return warp_variance_(self.native, hypotheses, out, aggregation=self.aggregation)
        D = hypotheses.shape[1]
        per_plane = chunk_volumes_per_plane(self.aggregation, self.features.shape[1]) * C
        step = depth_chunk_size(B, per_plane, D, H, W, depth_chunk)
        for start in range(0, D, step):
            stop = min(start + step, D)
            self.aggregate(hypotheses[:, start:stop], out[:, :, start:stop], inplace=True)
        return out

    def build(
        self,
        hypotheses: torch.Tensor,
        depth_chunk: Optional[int] = None,
        memory_format: torch.memory_format = torch.contiguous_format,
    ) -> torch.Tensor:
        """The whole volume ``(B, C|G, D, H, W)``.

        Differentiable when autograd is on and the features need a gradient (the variance through
        :func:`mvsblocks.cost.variance_function.variance_cost_volume_autograd`, group-wise correlation out of place),
        else built in place in depth chunks.

        Args:
            hypotheses: ``(B, D)`` or ``(B, D, H, W)``.
            depth_chunk: hypotheses per chunk in place (default: automatic).
            memory_format: the volume's layout: ``torch.contiguous_format`` (default) or
                ``torch.channels_last_3d``, written directly in that layout (in place and for the
                training variance; group-wise correlation under autograd is converted).
        """
        if self._uses_function():
            return self._variance_autograd(hypotheses, memory_format)
        if self.differentiable:
            return self.aggregate(hypotheses).contiguous(memory_format=memory_format)
        B, _, _, H, W = self.features.shape
        shape = (B, self.out_channels, hypotheses.shape[1], H, W)
        out = torch.empty(shape, dtype=self.dtype, device=self.ref.device, memory_format=memory_format)
        with torch.no_grad():
            return self.fill_(hypotheses, out, depth_chunk)


def _source_maps(features: torch.Tensor, src_T_ref: torch.Tensor, pixels: torch.Tensor) -> tuple[GridMaps, ...]:
    """The grid maps of every source view, in the features' sampling dtype, without gradient."""
    dtype = sampling_dtype(features.dtype)
    size = (features.shape[-2], features.shape[-1])
    with torch.no_grad():  # the cost volume's grid never differentiates
        return tuple(
            homography_grid_maps(src_T_ref[:, view].to(dtype), size, size, pixels)
            for view in range(1, features.shape[1])
        )


def _uses_native(features: torch.Tensor, aggregation: str, align_corners: bool, differentiable: bool) -> bool:
    """The one-pass kernel builds this volume: CPU float32 (or half) features, not compiling, and the variance
    (also under autograd) or the view-weighted variance (without)."""
    supported = features.device.type == "cpu" and features.dtype in (torch.float32, torch.float16, torch.bfloat16)
    kernel = aggregation == "variance" or (aggregation in NATIVE_AGGREGATIONS and not differentiable)
    return supported and kernel and align_corners and not torch.compiler.is_compiling() and native_warp_available()


def prepare_cost_volume(
    features: torch.Tensor,
    proj: torch.Tensor,
    aggregation: str = "variance",
    groups: Optional[int] = None,
    align_corners: bool = True,
    native: bool = False,
) -> PreparedCostVolume:
    """The per-call state of a cost volume (no input checks; :func:`cost_volume` validates).

    Args:
        features: ``(B, V, C, H, W)``; view 0 is the reference.
        proj: ``(B, V, 4, 4)`` at the features' resolution.
        aggregation, groups, align_corners, native: as for :func:`cost_volume`.
    """
    src_T_ref = relative_projection(proj, proj[:, :1])
    differentiable = torch.is_grad_enabled() and features.requires_grad
    one_pass = native and _uses_native(features, aggregation, align_corners, differentiable)
    ref = features[:, 0, :, None].to(torch.promote_types(features.dtype, torch.float32))
    in_place = aggregation in PER_CHANNEL_AGGREGATIONS and not differentiable and not one_pass
    ref_square = ref * ref if in_place else None
    size = (features.shape[-2], features.shape[-1])
    pixels = homogeneous_pixels(size, features.device, src_T_ref.dtype)
    maps = _source_maps(features, src_T_ref, pixels)
    inputs = NativeVarianceInputs.prepare(features, maps) if one_pass else None
    return PreparedCostVolume(
        features, src_T_ref, ref, ref_square, pixels, aggregation, groups, align_corners, maps, inputs
    )


def cost_volume(
    features: torch.Tensor,
    proj: ProjectionLike,
    hypotheses: torch.Tensor,
    aggregation: str = "variance",
    groups: Optional[int] = None,
    depth_chunk: Optional[int] = None,
    align_corners: bool = True,
    memory_format: torch.memory_format = torch.contiguous_format,
    native: bool = False,
) -> torch.Tensor:
    """Build the cost volume of a reference view against ``V - 1`` source views.

    Source views are warped (:func:`mvsblocks.geometry.homography_warp`) and aggregated one at a time.
    When autograd is off the volume is built in place, in depth chunks, straight into the output
    buffer; when it is on, it is differentiable with respect to ``features`` (the variance through
    :func:`mvsblocks.cost.variance_function.variance_cost_volume_autograd`, which keeps only the grids and the mean).

    Args:
        features: ``(B, V, C, H, W)``; view 0 is the reference.
        proj: ``(B, V, 4, 4)`` projection matrices at the features' resolution, or the
            :class:`~mvsblocks.geometry.Cameras` of the ``V`` views at that resolution
            (``cameras.scaled(1 / stride)``).
        hypotheses: ``(B, D)`` planes or ``(B, D, H, W)`` per-pixel depth hypotheses.
        aggregation: ``"variance"`` (the paper's default), ``"groupwise_correlation"``,
            ``"visible_variance"`` (the variance over the views that see each sample:
            :func:`mvsblocks.cost.visible_variance_aggregation`) or ``"view_weighted_variance"`` (the
            same with each seeing view weighted by its match:
            :func:`mvsblocks.cost.view_weighted_variance_aggregation`).
        groups: ``G`` for group-wise correlation; must divide ``C`` (refused with the variances).
        depth_chunk: hypotheses per chunk in inference (default: automatic, about 1/8 of ``D``).
        align_corners: see :func:`mvsblocks.geometry.homography_warp`.
        memory_format: the volume's layout, ``torch.contiguous_format`` or ``torch.channels_last_3d``
            (what oneDNN convolves; written directly in that layout).
        native: let the one-pass C++ kernel (:mod:`mvsblocks.cost.native.warp_variance`) build the
            variance (or, without autograd, the view-weighted variance) of CPU features: each sample goes
            straight into the running sums, no warped volume is stored (without autograd when
            ``memory_format`` is ``channels_last_3d``; with autograd through
            :class:`mvsblocks.cost.native.variance_function.NativeVarianceFunction`, which stores no grid).
            Equal to this function's PyTorch path to float rounding; ignored where the kernel can't be built
            (see :func:`mvsblocks.cost.native.native_warp_available`). The ``"fast"``
            :class:`~mvsblocks.cost.CostVolume` sets it.

    Returns:
        ``(B, C, D, H, W)`` for the variances, ``(B, G, D, H, W)`` for group-wise correlation (float32
        for half-precision features).

    Example:
        >>> P = torch.eye(4).repeat(1, 3, 1, 1)
        >>> P[..., :3, :3] = torch.tensor([[40.0, 0, 15.5], [0, 40, 11.5], [0, 0, 1]])
        >>> feats = torch.rand(1, 1, 8, 24, 32).expand(1, 3, 8, 24, 32)  # identical views
        >>> cost_volume(feats, P, torch.tensor([[1.0, 2.0]])).abs().max().item() < 1e-6
        True
    """
    proj = as_projection_matrices(proj)
    validate_cost_inputs(features, proj, hypotheses, aggregation, groups)
    prepared = prepare_cost_volume(features, proj, aggregation, groups, align_corners, native)
    return prepared.build(hypotheses, depth_chunk, memory_format)
