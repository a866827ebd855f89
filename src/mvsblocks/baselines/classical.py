"""A classical plane sweep with no learned weights: matching cost, aggregation, winner-take-all, refinement.

Convention:
    - Inputs as in :mod:`mvsblocks.baselines.sweep_costs`: ``images (B, V, C, H, W)`` (view 0 the
      reference), ``proj (B, V, 4, 4)`` at the images' resolution, ``hypotheses (B, D)`` planes (e.g.
      ``depth_min + arange(D) · interval``) or ``(B, D, H, W)`` per-pixel depths, ordered along ``D``.
    - Each depth slice of the matching cost is aggregated on its own: a box mean of radius ``r``
      (``"box"``), He et al.'s guided filter with the grey reference as guide (``"guided"``, Hosni et
      al.'s cost-volume filtering) or not at all (``"none"``). See :mod:`mvsblocks.baselines.filters`.
    - Winner-take-all picks the hypothesis ``j`` of lowest aggregated cost (the first one on ties).
      With ``subpixel`` and ``0 < j < D - 1``, the depth is that of the vertex of the parabola through
      the points ``(1 / d, cost)`` at ``j - 1, j, j + 1``: fitted in inverse depth, in which the image
      motion of a pinhole sweep is linear (for planes uniform in inverse depth it is the classic
      ``δ = (c₋ - c₊) / (2 (c₋ - 2 c₀ + c₊))`` planes), and kept between the midpoints to the
      neighbouring hypotheses. At ``j = 0``, ``j = D - 1`` or a flat triple the depth stays ``d_j``.
    - ``confidence = 1 - c_best / c_mean`` with ``c_mean`` the mean aggregated cost over the hypotheses
      some source view sees, clamped to ``[0, 1]``: a normalised form of Hu and Mordohai's average peak
      ratio (TPAMI 2012). It is 0 where the best hypothesis is no better than the average (texture-less
      or unseen pixels, or a mean cost below 1e-6 of the worst cost, where only rounding differs) and
      tends to 1 for a deep, distinct minimum.
    - Depth chunks are streamed: the full ``(B, D, H, W)`` volume is never held, so memory is that of one
      chunk (a few tens of MiB) plus a few ``(B, H, W)`` maps. No gradient.
"""

from __future__ import annotations

from typing import NamedTuple, Optional

import torch
from torch import nn

from mvsblocks.baselines.filters import guided_filter_unchecked, masked_box_filter, validate_radius_eps
from mvsblocks.baselines.sweep_costs import (
    SweepCost,
    prepare_matching,
    validate_cost_window,
    validate_matching_inputs,
)
from mvsblocks.validation import check_choice

__all__ = ["AGGREGATIONS", "ClassicalPlaneSweep", "PlaneSweepResult", "classical_plane_sweep", "validate_sweep_options"]

#: The cost aggregations of the classical plane sweep.
AGGREGATIONS = ("box", "guided", "none")
# the confidence is 0 where the mean cost is below this fraction of the worst cost (only rounding differs)
_FLOOR = 1e-6


class PlaneSweepResult(NamedTuple):
    """Result of :func:`classical_plane_sweep`.

    Attributes:
        depth: ``(B, H, W)`` the winning hypothesis, refined between its neighbours with ``subpixel``.
        confidence: ``(B, H, W)`` in ``[0, 1]``, ``1 - c_best / c_mean`` (see the module docstring).
        index: ``(B, H, W)`` int64, the winning hypothesis' index along ``D``.
    """

    depth: torch.Tensor
    confidence: torch.Tensor
    index: torch.Tensor


def validate_sweep_options(cost: str, window: int, aggregation: str, radius: int, eps: float, prefix: str = "") -> None:
    """Raise ``ValueError`` for settings :func:`classical_plane_sweep` cannot take.

    ``prefix`` is prepended to the names in the messages (``"sweep_"`` names the
    :class:`~mvsblocks.apps.reconstruct.ReconstructConfig` fields).

    Example:
        >>> validate_sweep_options("zncc", 4, "box", 2, 1e-4)
        Traceback (most recent call last):
        ...
        ValueError: `window` must be odd, got 4
    """
    validate_cost_window(cost, window, prefix)
    check_choice(aggregation, f"{prefix}aggregation", AGGREGATIONS)
    validate_radius_eps(radius, eps, prefix)


class _StreamingArgmin:
    """The running minimum over depth chunks, with the costs of its two neighbouring hypotheses."""

    def __init__(self, like: torch.Tensor) -> None:
        self.best = torch.full_like(like, float("inf"))
        self.index = torch.zeros(like.shape, dtype=torch.long, device=like.device)
        self.before, self.after = self.best.clone(), self.best.clone()
        self.total, self.seen = torch.zeros_like(like), torch.zeros_like(like)
        self.last: Optional[torch.Tensor] = None  # the previous chunk's last slice

    def update(self, start: int, chunk: torch.Tensor, seen: torch.Tensor) -> None:
        if self.last is not None:  # the previous best was that chunk's last slice: its next neighbour is here
            self.after = torch.where(self.index == start - 1, chunk[:, 0], self.after)
        value, where = chunk.min(dim=1)
        inf = torch.full_like(chunk[:, :1], float("inf"))
        padded = torch.cat([inf if self.last is None else self.last[:, None], chunk, inf], dim=1)
        better = value < self.best
        self.before = torch.where(better, padded.gather(1, where[:, None])[:, 0], self.before)
        self.after = torch.where(better, padded.gather(1, where[:, None] + 2)[:, 0], self.after)
        self.best = torch.where(better, value, self.best)
        self.index = torch.where(better, where + start, self.index)
        weights = seen.to(chunk.dtype)
        self.total += (chunk * weights).sum(dim=1)
        self.seen += weights.sum(dim=1)
        self.last = chunk[:, -1].clone()

    def confidence(self, floor: torch.Tensor) -> torch.Tensor:
        """``1 - c_best / c_mean`` over the seen hypotheses, in ``[0, 1]`` (0 where ``c_mean <= floor``)."""
        mean = self.total / self.seen.clamp_min(1.0)
        ok = (self.seen > 0) & (mean > floor)
        ratio = self.best / torch.where(ok, mean, torch.ones_like(mean))
        return torch.where(ok, 1.0 - ratio, torch.zeros_like(ratio)).clamp(0.0, 1.0)

    def refined_depth(self, hypotheses: torch.Tensor) -> torch.Tensor:
        """The parabola's vertex through the winner and its neighbours, in inverse depth (see the module)."""
        last = hypotheses.shape[1] - 1
        inverse = _at(hypotheses, self.index).reciprocal()
        a = _at(hypotheses, (self.index - 1).clamp(0, last)).reciprocal() - inverse
        b = _at(hypotheses, (self.index + 1).clamp(0, last)).reciprocal() - inverse
        rise_a, rise_b = self.before - self.best, self.after - self.best
        denominator = 2.0 * (rise_a * b - rise_b * a)
        ok = torch.isfinite(rise_a) & torch.isfinite(rise_b) & (denominator != 0)
        vertex = (rise_a * b * b - rise_b * a * a) / torch.where(ok, denominator, torch.ones_like(denominator))
        vertex = torch.where(ok, vertex, torch.zeros_like(vertex))
        vertex = vertex.clamp(torch.minimum(a, b) / 2.0, torch.maximum(a, b) / 2.0)  # between the midpoints
        return (inverse + vertex).reciprocal()


def _at(hypotheses: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """``hypotheses (B, D)`` or ``(B, D, H, W)`` at ``index (B, H, W)``."""
    if hypotheses.dim() == 2:
        return hypotheses.gather(1, index.flatten(1)).view_as(index)
    return hypotheses.gather(1, index[:, None])[:, 0]


def _aggregate(
    chunk: SweepCost, worst: torch.Tensor, guide: torch.Tensor, aggregation: str, radius: int, eps: float
) -> torch.Tensor:
    """One chunk's costs aggregated per depth slice; unseen samples neither spread nor win (worst cost)."""
    cost, seen = chunk
    if aggregation == "none" or radius == 0:
        return cost
    weights = seen.to(cost.dtype)
    if aggregation == "box":
        local = masked_box_filter(cost, weights, radius)  # the mean of the seen costs around
    else:  # unseen samples within 2r (all that reach a seen output) take the mean of the seen costs around
        filled = torch.where(seen, cost, masked_box_filter(cost, weights, 2 * radius))
        local = guided_filter_unchecked(guide, filled, radius, eps)
    return torch.where(seen, local, worst.expand_as(cost))


def classical_plane_sweep(
    images: torch.Tensor,
    proj: torch.Tensor,
    hypotheses: torch.Tensor,
    *,
    cost: str = "census",
    window: int = 5,
    grey: bool = True,
    aggregation: str = "guided",
    radius: int = 4,
    eps: float = 1e-4,
    subpixel: bool = True,
    depth_chunk: Optional[int] = None,
) -> PlaneSweepResult:
    """Depth of the reference view by a plane sweep with no learned weights.

    The matching cost of every hypothesis (:func:`~mvsblocks.baselines.matching_cost_volume`) is
    aggregated per depth slice, then winner-take-all, with optional parabolic sub-plane refinement.
    :func:`~mvsblocks.baselines.plane_sweep` (variance, 5×5 box, WTA) stays the reference baseline.

    Args:
        images: ``(B, V, C, H, W)``, view 0 the reference, ``V >= 2``, finite.
        proj: ``(B, V, 4, 4)`` projection matrices ``pad(K) @ E`` at the images' resolution.
        hypotheses: ``(B, D)`` planes or ``(B, D, H, W)`` per-pixel depths, ordered along ``D``.
        cost: ``"zncc"`` (``1 - ZNCC``), ``"census"`` (Hamming) or ``"variance"``.
        window: odd side of the matching window (``>= 3``; ``>= 1`` for the variance).
        grey: match grey levels (else ZNCC and the variance are averaged over the channels).
        aggregation: ``"box"``, ``"guided"`` or ``"none"``.
        radius: ``r >= 0`` of the aggregation window ``(2r + 1)²``.
        eps: ``> 0``, the guided filter's regularisation, in squared intensity units of the images.
        subpixel: refine the winner with the parabola through its neighbours' costs (in inverse depth).
        depth_chunk: hypotheses scored at a time (default: automatic).

    Returns:
        :class:`PlaneSweepResult` ``(depth, confidence, index)``, each ``(B, H, W)``.

    Example:
        >>> from mvsblocks.synthetic import horizontal_rig, render_plane_views
        >>> from mvsblocks.geometry import projection_matrices
        >>> K, E = horizontal_rig(3, 32, 48, focal=40.0, baseline=2.0)
        >>> views = render_plane_views(K, E, 32, 48, torch.tensor([0, 0, 20.0]), torch.tensor([0, 0, 1.0]))
        >>> proj = projection_matrices(K, E).float()[None]
        >>> planes = (10.0 + 0.5 * torch.arange(40.0))[None]
        >>> out = classical_plane_sweep(views.images[None], proj, planes)
        >>> error = (out.depth - 20.0).abs()[..., 4:]  # no source sees the 4 leftmost columns at depth 20
        >>> bool((error < 0.5).float().mean() > 0.98), out.confidence.shape
        (True, torch.Size([1, 32, 48]))
    """
    validate_sweep_options(cost, window, aggregation, radius, eps)  # before the value checks' device sync
    validate_matching_inputs(images, proj, hypotheses, cost, window)
    with torch.no_grad():
        sweep = prepare_matching(images, proj, cost, window, grey)
        guide = images[:, 0].to(sweep.reference.dtype).mean(dim=1, keepdim=True)
        argmin = _StreamingArgmin(guide[:, 0])
        for start, chunk in sweep.chunks(hypotheses, depth_chunk):
            argmin.update(start, _aggregate(chunk, sweep.worst, guide, aggregation, radius, eps), chunk.seen)
        planes = hypotheses.to(guide.dtype)
        depth = argmin.refined_depth(planes) if subpixel else _at(planes, argmin.index)
        return PlaneSweepResult(depth, argmin.confidence(_FLOOR * sweep.worst[:, 0]), argmin.index)


class ClassicalPlaneSweep(nn.Module):
    """Module form of :func:`classical_plane_sweep`; holds its settings (no weights).

    Args:
        cost, window, grey, aggregation, radius, eps, subpixel, depth_chunk: as for
            :func:`classical_plane_sweep`.

    Shape:
        - images: ``(B, V, C, H, W)``, proj: ``(B, V, 4, 4)``, hypotheses: ``(B, D)`` or ``(B, D, H, W)``
        - output: :class:`PlaneSweepResult` of ``(B, H, W)`` maps

    Example:
        >>> sweep = ClassicalPlaneSweep(cost="census", aggregation="box", radius=2)
        >>> P = torch.eye(4).repeat(1, 2, 1, 1)
        >>> P[..., :3, :3] = torch.tensor([[40.0, 0, 15.5], [0, 40, 11.5], [0, 0, 1]])
        >>> sweep(torch.rand(1, 1, 3, 24, 32).expand(1, 2, 3, 24, 32), P, torch.tensor([[1.0, 2.0]])).depth.shape
        torch.Size([1, 24, 32])
    """

    def __init__(
        self,
        cost: str = "census",
        window: int = 5,
        grey: bool = True,
        aggregation: str = "guided",
        radius: int = 4,
        eps: float = 1e-4,
        subpixel: bool = True,
        depth_chunk: Optional[int] = None,
    ) -> None:
        super().__init__()
        validate_sweep_options(cost, window, aggregation, radius, eps)
        self.cost, self.window, self.grey = cost, window, grey
        self.aggregation, self.radius, self.eps = aggregation, radius, eps
        self.subpixel, self.depth_chunk = subpixel, depth_chunk

    def forward(self, images: torch.Tensor, proj: torch.Tensor, hypotheses: torch.Tensor) -> PlaneSweepResult:
        return classical_plane_sweep(
            images, proj, hypotheses, cost=self.cost, window=self.window, grey=self.grey,
            aggregation=self.aggregation, radius=self.radius, eps=self.eps, subpixel=self.subpixel,
            depth_chunk=self.depth_chunk,
        )  # fmt: skip

    def extra_repr(self) -> str:
        return f"cost={self.cost!r}, window={self.window}, aggregation={self.aggregation!r}, radius={self.radius}"
