"""Multi-view matching costs of a plane sweep: every source view warped onto the reference and scored.

Convention:
    - ``images (B, V, C, H, W)``, view 0 the reference; ``proj (B, V, 4, 4)`` projection matrices
      ``pad(K) @ E`` at the images' resolution; ``hypotheses (B, D)`` fronto-parallel planes or
      ``(B, D, H, W)`` per-pixel depths (camera z of the reference).
    - Each source view is warped per hypothesis with the library's plane-induced homography
      (:mod:`mvsblocks.geometry.homography_grid`, bilinear, integer pixel centres) together with its
      validity mask (in front of the source camera and inside the source image).
    - ``"zncc"``: ``1 - ZNCC`` over a ``window × window`` window (:func:`~mvsblocks.baselines.zncc`), in
      ``[0, 2]``; 1 is the neutral cost of a texture-less window. ``"census"``: the normalised Hamming
      distance of census strings (:func:`~mvsblocks.baselines.census_distance`), in ``[0, 1]``.
      Both are averaged over the source views whose warped sample is valid at the pixel.
    - ``"variance"``: the per-channel variance of the reference and the valid warped source samples
      (MVSNet's metric on raw intensities), averaged over channels, then over the window's seen samples.
    - Where no source view sees a pixel at a hypothesis, the cost is the worst one: 2 (ZNCC), 1 (census),
      ``max((max - min)² / 4, mean square)`` of the batch item's intensities (variance, at least the
      largest possible variance), so such a plane never wins.
    - ``grey=True`` averages the colour channels first; census is always grey.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import NamedTuple, Optional

import torch

from mvsblocks.baselines.filters import masked_box_filter
from mvsblocks.baselines.matching import census_hamming, census_tolerance, check_window, window_zncc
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
from mvsblocks.validation import Rule, check_choice, check_dim_size, check_rules, validate_sweep_inputs

__all__ = [
    "COSTS",
    "MatchingSweep",
    "SweepCost",
    "matching_cost_volume",
    "prepare_matching",
    "validate_cost_window",
    "validate_matching_inputs",
]

#: The matching costs of the classical plane sweep.
COSTS = ("zncc", "census", "variance")
# a depth chunk holds about this many elements per temporary volume
_CHUNK_ELEMENTS = 1 << 23


def validate_cost_window(cost: str, window: int, prefix: str = "") -> None:
    """Raise ``ValueError`` for an unknown ``cost`` or a ``window`` it cannot take.

    ZNCC and census need an odd window ``>= 3``; the variance an odd window ``>= 1`` (1: no box filter).
    ``prefix`` is prepended to the names in the messages (e.g. ``"sweep_"`` for a settings field).
    """
    check_choice(cost, f"{prefix}cost", COSTS)
    check_window(window, f"{prefix}window", 1 if cost == "variance" else 3)


def validate_matching_inputs(
    images: torch.Tensor, proj: torch.Tensor, hypotheses: torch.Tensor, cost: str, window: int
) -> None:
    """Raise a clear error for inputs :func:`matching_cost_volume` cannot take (one device sync).

    Checks the warp's rules (:func:`mvsblocks.geometry.validate_sweep_inputs`: shapes, dtypes, finite and
    invertible projections, finite positive hypotheses), ``V >= 2``, per-pixel hypotheses of the images'
    size, finite images, and the cost and its window.
    """
    rules = validate_sweep_inputs(("images", images), {"proj": proj}, ("hypotheses", hypotheses), views=True)
    if images.shape[1] < 2:
        raise ValueError(f"`images` must hold V >= 2 views (reference + sources), got V={images.shape[1]}")
    if hypotheses.dim() == 4:
        check_dim_size(hypotheses, "hypotheses", 2, images.shape[3], "H", "images")
        check_dim_size(hypotheses, "hypotheses", 3, images.shape[4], "W", "images")
    validate_cost_window(cost, window)
    rules.append(Rule(~torch.isfinite(images.detach()).all(), "`images` must be finite, but it contains NaN or inf"))
    check_rules(rules)


def _depth_chunk(cost: str, B: int, C: int, D: int, H: int, W: int, depth_chunk: Optional[int]) -> int:
    if depth_chunk is not None:
        return max(1, min(int(depth_chunk), D))
    channels = {"zncc": 2 + 5 * C, "census": 4, "variance": 3 * C + 1}[cost]
    return max(1, min(D, _CHUNK_ELEMENTS // max(B * H * W * channels, 1)))


class SweepCost(NamedTuple):
    """The matching cost of a depth chunk.

    Attributes:
        cost: ``(B, d, H, W)``, averaged over the source views that see each sample; the worst cost where
            none does.
        seen: ``(B, d, H, W)`` bool, True where at least one source view sees the sample.
    """

    cost: torch.Tensor
    seen: torch.Tensor


class MatchingSweep(NamedTuple):
    """What every depth chunk of one sweep shares; :meth:`costs` scores any subset of hypotheses.

    Made by :func:`prepare_matching`.

    Attributes:
        reference: ``(B, C', H, W)`` the reference as scored (grey or not; centred for ZNCC).
        sources: the ``V - 1`` source images, prepared alike.
        maps: the :class:`~mvsblocks.geometry.homography_grid.GridMaps` of each source view.
        cost: ``"zncc"``, ``"census"`` or ``"variance"``.
        window: the matching window.
        worst: ``(B, 1, 1, 1)`` the cost of a hypothesis no source view sees.
    """

    reference: torch.Tensor
    sources: tuple[torch.Tensor, ...]
    maps: tuple[GridMaps, ...]
    cost: str
    window: int
    worst: torch.Tensor

    def costs(self, hypotheses: torch.Tensor) -> SweepCost:
        """The :class:`SweepCost` of ``hypotheses (B, D')`` or ``(B, D', H, W)`` (autograd off)."""
        B, C, H, W = self.reference.shape
        D = hypotheses.shape[1]
        total = self.reference.new_zeros(B, D, H, W)
        count = self.reference.new_zeros(B, D, H, W)
        if self.cost == "variance":
            ref = self.reference[:, None]  # (B, 1, C, H, W)
            first, second = ref.expand(B, D, C, H, W).clone(), (ref * ref).expand(B, D, C, H, W).clone()
        for source, maps in zip(self.sources, self.maps):
            grid, in_front = grid_from_maps(maps, hypotheses)
            valid = inside_mask(grid, in_front)  # (B, D, H, W)
            warped = sample_source_view(source, grid).transpose(1, 2)  # (B, D, C, H, W)
            weights = valid.to(total.dtype)
            if self.cost == "zncc":
                score = window_zncc(self.reference[:, None], warped, weights[:, :, None], self.window // 2)
                total.addcmul_(1.0 - score, weights)
            elif self.cost == "census":
                tolerances = (census_tolerance(self.reference), census_tolerance(source))
                distance = census_hamming(self.reference, warped[:, :, 0], valid, self.window, tolerances)
                total.addcmul_(distance, weights)
            else:
                warped = warped * weights[:, :, None]
                first += warped
                second.addcmul_(warped, warped)
            count += weights
        seen = count > 0
        if self.cost == "variance":
            n = (count + 1.0)[:, :, None]
            variance = (second / n - (first / n).square()).clamp_min(0.0).mean(dim=2)
            total = masked_box_filter(variance, seen.to(variance.dtype), self.window // 2)
        else:
            total = total / count.clamp_min(1.0)
        return SweepCost(torch.where(seen, total, self.worst.expand_as(total)), seen)

    def chunks(self, hypotheses: torch.Tensor, depth_chunk: Optional[int] = None) -> Iterator[tuple[int, SweepCost]]:
        """Yield ``(start, SweepCost)`` for consecutive depth chunks of ``hypotheses``."""
        B, C, H, W = self.reference.shape
        D = hypotheses.shape[1]
        step = _depth_chunk(self.cost, B, C, D, H, W, depth_chunk)
        for start in range(0, D, step):
            yield start, self.costs(hypotheses[:, start : start + step])


def _worst(cost: str, images: torch.Tensor) -> torch.Tensor:
    B = images.shape[0]
    if cost == "zncc":
        return images.new_full((B, 1, 1, 1), 2.0)
    if cost == "census":
        return images.new_ones((B, 1, 1, 1))
    flat = images.reshape(B, -1)
    spread = flat.amax(dim=1) - flat.amin(dim=1)
    bound = torch.maximum(spread.square() / 4.0, flat.square().mean(dim=1))  # also a scale for flat images
    return bound.clamp_min(1e-12).reshape(B, 1, 1, 1)


def prepare_matching(images: torch.Tensor, proj: torch.Tensor, cost: str, window: int, grey: bool) -> MatchingSweep:
    """The per-call state of a sweep (no input checks; :func:`matching_cost_volume` validates).

    Args:
        images, proj, cost, window, grey: as for :func:`matching_cost_volume`.
    """
    dtype = sampling_dtype(images.dtype)
    prepared = images.to(dtype)
    if grey or cost == "census":
        prepared = prepared.mean(dim=2, keepdim=True)
    if cost == "zncc":  # any constant per image: it conditions the box-filtered moments
        prepared = prepared - prepared.mean(dim=(-2, -1), keepdim=True)
    size = (images.shape[-2], images.shape[-1])
    src_T_ref = relative_projection(proj, proj[:, :1]).to(dtype)
    pixels = homogeneous_pixels(size, images.device, dtype)
    maps = tuple(homography_grid_maps(src_T_ref[:, v], size, size, pixels) for v in range(1, images.shape[1]))
    sources = tuple(prepared[:, v] for v in range(1, images.shape[1]))
    return MatchingSweep(prepared[:, 0], sources, maps, cost, window, _worst(cost, prepared))


def matching_cost_volume(
    images: torch.Tensor,
    proj: torch.Tensor,
    hypotheses: torch.Tensor,
    cost: str = "census",
    window: int = 5,
    grey: bool = True,
    depth_chunk: Optional[int] = None,
) -> torch.Tensor:
    """The matching cost of every reference pixel and hypothesis, averaged over the source views that see it.

    The whole volume is returned; :func:`~mvsblocks.baselines.classical_plane_sweep` streams the same
    chunks instead, so its memory does not grow with ``D``.

    Args:
        images: ``(B, V, C, H, W)``, view 0 the reference, ``V >= 2``.
        proj: ``(B, V, 4, 4)`` projection matrices at the images' resolution.
        hypotheses: ``(B, D)`` planes or ``(B, D, H, W)`` per-pixel depths.
        cost: ``"zncc"``, ``"census"`` or ``"variance"`` (see the module docstring).
        window: odd side of the matching window (``>= 3``; ``>= 1`` for the variance).
        grey: average the colour channels first (census always does).
        depth_chunk: hypotheses scored at a time (default: automatic, a few tens of MiB per chunk).

    Returns:
        ``(B, D, H, W)``, lower is better (float32; float64 for float64 images).

    Example:
        >>> from mvsblocks.synthetic import horizontal_rig, render_plane_views
        >>> from mvsblocks.geometry import projection_matrices
        >>> K, E = horizontal_rig(3, 32, 48, focal=40.0, baseline=2.0)
        >>> views = render_plane_views(K, E, 32, 48, torch.tensor([0, 0, 20.0]), torch.tensor([0, 0, 1.0]))
        >>> proj = projection_matrices(K, E).float()[None]
        >>> cost = matching_cost_volume(views.images[None], proj, torch.tensor([[10.0, 20.0, 40.0]]))
        >>> cost.shape, cost[0, :, 16, 24].argmin().item()  # the plane at depth 20 matches best
        (torch.Size([1, 3, 32, 48]), 1)
    """
    validate_matching_inputs(images, proj, hypotheses, cost, window)
    with torch.no_grad():
        sweep = prepare_matching(images, proj, cost, window, grey)
        return torch.cat([chunk.cost for _, chunk in sweep.chunks(hypotheses, depth_chunk)], dim=1)
