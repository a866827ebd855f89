"""Per-pixel depth-range samplers behind one interface (paper Eq. 4 and its baselines).

A sampler turns the previous stage into the next stage's hypotheses:

1. ``half_widths`` gives the range below and above the previous depth ``d``, at the previous
   resolution: ``FixedRange`` (CasMVSNet) ``(D_k/2) r_k Δ0``; ``VarianceRange`` (UCSNet)
   ``[min(d, λσ), λσ]``; ``LearnedRange`` (DDR-Net) ``λ C``.
2. ``bounds`` = ``[d - below, d + above]``, clamped to the scene's ``[min, max]`` when asked.
3. ``forward`` upsamples the unclamped bounds bilinearly (``align_corners=False``) to the next size,
   clamps when asked and samples ``D_k`` hypotheses uniformly, spacing ``(hi - lo) / (D_k - 1)``.

Convention:
    ``r_k`` is the stage's interval ratio (4, 2, 1 on DTU) and ``Δ0`` the scene's base interval
    (:class:`mvsblocks.ranges.SceneRange`), both per batch item.
"""

from __future__ import annotations

from typing import NamedTuple, Optional

import torch
import torch.nn.functional as F
from torch import nn

from mvsblocks._checks import check_positive_int
from mvsblocks.ranges.scene import SceneRange, uniform_hypotheses

__all__ = [
    "SAMPLERS",
    "DepthRangeSampler",
    "FixedRange",
    "FullRange",
    "LearnedRange",
    "PreviousStage",
    "RangeSample",
    "VarianceRange",
    "make_sampler",
]


class PreviousStage(NamedTuple):
    """What a sampler reads from the previous stage (all at that stage's resolution).

    Attributes:
        depth: ``(B, h, w)``.
        probability: ``(B, D_prev, h, w)``.
        hypotheses: ``(B, D_prev, h, w)`` or ``(B, D_prev)``.
        uncertainty: ``(B, h, w)`` REM output ``C``, or ``None``.
    """

    depth: torch.Tensor
    probability: torch.Tensor
    hypotheses: torch.Tensor
    uncertainty: Optional[torch.Tensor] = None


class RangeSample(NamedTuple):
    """A sampled range.

    Attributes:
        hypotheses: ``(B, D_k, H, W)``, uniformly spaced from ``lo`` to ``hi``.
        lo: ``(B, H, W)`` lower bound.
        hi: ``(B, H, W)`` upper bound.
    """

    hypotheses: torch.Tensor
    lo: torch.Tensor
    hi: torch.Tensor


def _upsample(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    if tuple(x.shape[-2:]) == tuple(size):
        return x
    return F.interpolate(x.unsqueeze(1), size=size, mode="bilinear", align_corners=False).squeeze(1)


def _clamp(lo: torch.Tensor, hi: torch.Tensor, scene: SceneRange) -> tuple[torch.Tensor, torch.Tensor]:
    depth_min, depth_max = scene.view()
    return torch.maximum(lo, depth_min), torch.minimum(hi, depth_max)


def _stage_interval(interval_ratio: float, scene: SceneRange, like: torch.Tensor, factor: float = 1.0) -> torch.Tensor:
    """``factor · r_k · Δ0`` per item as ``(B, 1, 1)``, formed in float64 and rounded once to ``like``'s dtype."""
    return (factor * interval_ratio * scene.interval.double()).to(like.dtype).view(-1, 1, 1)


class DepthRangeSampler(nn.Module):
    """Base class: subclasses define :meth:`half_widths`."""

    def half_widths(
        self,
        prev: PreviousStage,
        num_hypotheses: int,
        interval_ratio: float,
        scene: SceneRange,
        size: tuple[int, int],
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(below, above)``, broadcastable to ``(B, *size)``: the range is ``[d - below, d + above]``.

        Maps the widths depend on (``C``, ``σ``) are upsampled to ``size`` before they are scaled, in the
        order of operations of the official code.
        """
        raise NotImplementedError

    def _bounds_at(
        self,
        prev: PreviousStage,
        num_hypotheses: int,
        interval_ratio: float,
        scene: SceneRange,
        size: tuple[int, int],
        clamp: bool,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        depth = _upsample(prev.depth, size)
        below, above = self.half_widths(prev, num_hypotheses, interval_ratio, scene, size)
        lo, hi = depth - below, depth + above
        return _clamp(lo, hi, scene) if clamp else (lo, hi)

    def bounds(
        self,
        prev: PreviousStage,
        num_hypotheses: int,
        interval_ratio: float,
        scene: SceneRange,
        clamp: bool,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The next range ``(lo, hi)`` at the previous stage's resolution ``(B, h, w)``."""
        size = (prev.depth.shape[-2], prev.depth.shape[-1])
        return self._bounds_at(prev, num_hypotheses, interval_ratio, scene, size, clamp)

    def forward(
        self,
        prev: Optional[PreviousStage],
        num_hypotheses: int,
        interval_ratio: float,
        size: tuple[int, int],
        scene: SceneRange,
        clamp: bool = True,
    ) -> RangeSample:
        """Sample ``num_hypotheses`` per pixel at ``size = (H, W)``.

        Args:
            prev: the previous stage (detached by the caller).
            num_hypotheses: ``D_k``.
            interval_ratio: ``r_k``.
            size: the next stage's ``(H, W)``.
            scene: per-item scene bounds and ``Δ0``.
            clamp: clamp the range to the scene bounds.

        Returns:
            :class:`RangeSample` at ``size``.
        """
        check_positive_int(num_hypotheses, "num_hypotheses")
        if prev is None:
            raise ValueError(f"{type(self).__name__} needs the previous stage; use FullRange for the first stage")
        lo, hi = self._bounds_at(prev, num_hypotheses, interval_ratio, scene, size, clamp)
        return RangeSample(uniform_hypotheses(lo, hi, num_hypotheses), lo, hi)


class FullRange(DepthRangeSampler):
    """The first stage's sweep over the whole scene range ``[min, max]``.

    Args:
        inverse_depth: space the hypotheses uniformly in inverse depth (better for unbounded scenes).

    Example:
        >>> scene = SceneRange.from_depth_values(torch.linspace(425.0, 935.0, 192)[None])
        >>> FullRange()(None, 48, 4.0, (8, 10), scene).hypotheses.shape
        torch.Size([1, 48, 8, 10])
    """

    def __init__(self, inverse_depth: bool = False) -> None:
        super().__init__()
        self.inverse_depth = inverse_depth

    def forward(
        self,
        prev: Optional[PreviousStage],
        num_hypotheses: int,
        interval_ratio: float,
        size: tuple[int, int],
        scene: SceneRange,
        clamp: bool = True,
    ) -> RangeSample:
        check_positive_int(num_hypotheses, "num_hypotheses")
        planes = uniform_hypotheses(scene.sweep_min, scene.sweep_max, num_hypotheses, self.inverse_depth)
        B = planes.shape[0]
        hypotheses = planes[:, :, None, None].expand(B, num_hypotheses, *size)
        lo = scene.sweep_min.view(-1, 1, 1).expand(B, *size)
        hi = scene.sweep_max.view(-1, 1, 1).expand(B, *size)
        return RangeSample(hypotheses, lo, hi)

    def extra_repr(self) -> str:
        return f"inverse_depth={self.inverse_depth}"


class FixedRange(DepthRangeSampler):
    """CasMVSNet's fixed range ``d ± scale · (D_k / 2) · r_k · Δ0``.

    Example:
        >>> scene = SceneRange.from_depth_values(torch.linspace(425.0, 935.0, 192)[None])
        >>> prev = PreviousStage(torch.full((1, 4, 5), 600.0), None, None)
        >>> lo, hi = FixedRange().bounds(prev, 32, 2.0, scene, clamp=False)
        >>> round(float(hi[0, 0, 0] - lo[0, 0, 0]), 3)  # 32 * 2 * (510 / 192)
        170.0
    """

    def __init__(self, scale: float = 1.0) -> None:
        super().__init__()
        self.scale = scale

    def half_widths(self, prev, num_hypotheses, interval_ratio, scene, size):
        half = _stage_interval(interval_ratio, scene, prev.depth, self.scale * num_hypotheses / 2)
        return half, half

    def extra_repr(self) -> str:
        return f"scale={self.scale}"


class VarianceRange(DepthRangeSampler):
    """UCSNet's variance range ``[d - min(d, λσ), d + λσ]`` with ``σ² = Σ_j P_j (L_j - d)²``.

    Args:
        lam: ``λ`` (1.5 in UCSNet).
        min_half_width: the smallest ``λσ``, in units of the stage interval ``r_k Δ0``, so that a
            peaked distribution never collapses the range to zero width.

    Example:
        >>> scene = SceneRange.from_depth_values(torch.linspace(425.0, 935.0, 192)[None])
        >>> L = torch.linspace(500.0, 700.0, 48).view(1, 48, 1, 1)
        >>> p = torch.full((1, 48, 1, 1), 1 / 48)
        >>> prev = PreviousStage((p * L).sum(1), p, L)
        >>> lo, hi = VarianceRange().bounds(prev, 32, 2.0, scene, clamp=False)
        >>> bool(lo < 600 < hi)
        True
    """

    def __init__(self, lam: float = 1.5, min_half_width: float = 1.0) -> None:
        super().__init__()
        self.lam = lam
        self.min_half_width = min_half_width

    def half_widths(self, prev, num_hypotheses, interval_ratio, scene, size):
        if prev.probability is None or prev.hypotheses is None:
            raise ValueError("VarianceRange needs the previous probability volume and hypotheses")
        hyp = prev.hypotheses
        hyp = hyp.view(*hyp.shape, 1, 1) if hyp.dim() == 2 else hyp
        variance = (prev.probability * (hyp - prev.depth.unsqueeze(1)).square()).sum(1)
        sigma = _upsample(variance.clamp(min=0).sqrt(), size)
        floor = _stage_interval(interval_ratio, scene, sigma, self.min_half_width)
        above = torch.maximum(self.lam * sigma, floor)
        below = torch.minimum(_upsample(prev.depth, size).clamp(min=0), above)
        return below, above

    def extra_repr(self) -> str:
        return f"lam={self.lam}, min_half_width={self.min_half_width}"


class LearnedRange(DepthRangeSampler):
    """DDR-Net's learned range ``d ± λ · C`` (paper Eq. 4) from the REM uncertainty ``C``.

    Args:
        lam: ``λ`` in scene units. ``None`` (default) uses the official half-width
            ``scale · (D_k / 2) · r_k · Δ0 · C``, i.e. ``λ = scale · (D_k / 2) · r_k · Δ0``.
        scale: the factor of the official form (1.5).

    Example:
        >>> scene = SceneRange.from_depth_values(torch.linspace(425.0, 935.0, 192)[None])
        >>> prev = PreviousStage(torch.full((1, 4, 5), 600.0), None, None, torch.ones(1, 4, 5))
        >>> lo, hi = LearnedRange().bounds(prev, 32, 2.0, scene, clamp=False)
        >>> round(float(hi[0, 0, 0] - lo[0, 0, 0]), 3)  # 1.5 * 32 * 2 * (510 / 192)
        255.0
    """

    def __init__(self, lam: Optional[float] = None, scale: float = 1.5) -> None:
        super().__init__()
        self.lam = lam
        self.scale = scale

    def half_widths(self, prev, num_hypotheses, interval_ratio, scene, size):
        if prev.uncertainty is None:
            raise ValueError("LearnedRange needs the previous stage's REM uncertainty `C`, got None")
        uncertainty = _upsample(prev.uncertainty, size)
        if self.lam is not None:
            half = self.lam * uncertainty
            return half, half
        # The official code forms the two sides in different orders; keep both for bitwise parity.
        below = num_hypotheses / 2 * uncertainty * _stage_interval(interval_ratio, scene, uncertainty) * self.scale
        above = _stage_interval(interval_ratio, scene, uncertainty, num_hypotheses / 2) * uncertainty * self.scale
        return below, above

    def extra_repr(self) -> str:
        return f"lam={self.lam}, scale={self.scale}"


SAMPLERS = {"learned": LearnedRange, "fixed": FixedRange, "variance": VarianceRange}


def make_sampler(kind: str, **kwargs) -> DepthRangeSampler:
    """Build a sampler by name: ``"learned"``, ``"fixed"`` or ``"variance"``."""
    if kind not in SAMPLERS:
        raise ValueError(f"`kind` must be one of {tuple(SAMPLERS)}, got {kind!r}")
    return SAMPLERS[kind](**kwargs)
