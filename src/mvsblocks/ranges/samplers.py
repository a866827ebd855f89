"""The depth-range samplers (paper Eq. 4 and its baselines) behind the one interface of
:mod:`mvsblocks.ranges.sampler_base`.

- :class:`FullRange`: the first stage's sweep over the whole scene range.
- :class:`FixedRange` (CasMVSNet): ``d ± (D_k/2) r_k Δ0``.
- :class:`VarianceRange` (UCSNet): ``[d - min(d, λσ), d + λσ]``.
- :class:`LearnedRange` (DDR-Net): ``d ± λ C`` from the REM uncertainty ``C``.

Example:
    >>> scene = SceneRange.from_depth_values(torch.linspace(425.0, 935.0, 192)[None])
    >>> first = FullRange(48)(None, scene, (8, 10))
    >>> prev = PreviousStage(first.hypotheses[:, 20], None, None, torch.ones(1, 8, 10))
    >>> LearnedRange(32, 2.0)(prev, scene, (16, 20)).hypotheses.shape
    torch.Size([1, 32, 16, 20])
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar, Optional

import torch

from mvsblocks.ranges.sampler_base import (
    DepthRangeSampler,
    PreviousStage,
    RangeSample,
    RelativeRange,
    check_previous_stage,
    stage_interval,
    upsample_map,
)
from mvsblocks.ranges.scene import SceneRange, uniform_hypotheses

__all__ = ["FixedRange", "FullRange", "LearnedRange", "VarianceRange"]


class FullRange(DepthRangeSampler):
    """The sweep over the whole scene range ``[min, max]``, the same at every pixel (the first stage).

    Args:
        num_hypotheses: ``D_0``.
        inverse_depth: space the hypotheses uniformly in inverse depth (better for unbounded scenes).

    Example:
        >>> scene = SceneRange.from_depth_values(torch.linspace(425.0, 935.0, 192)[None])
        >>> FullRange(48)(None, scene, (8, 10)).hypotheses.shape
        torch.Size([1, 48, 8, 10])
    """

    def __init__(self, num_hypotheses: int, *, inverse_depth: bool = False) -> None:
        super().__init__(num_hypotheses)
        self.inverse_depth = inverse_depth

    def forward(self, prev: Optional[PreviousStage], scene: SceneRange, size: tuple[int, int]) -> RangeSample:
        D = self.num_hypotheses
        planes = uniform_hypotheses(scene.sweep_min, scene.sweep_max, D, self.inverse_depth)
        B = planes.shape[0]
        lo, hi = self._range(scene, size)
        return RangeSample(planes[:, :, None, None].expand(B, D, *size), lo, hi)

    def bounds(self, prev: PreviousStage, scene: SceneRange) -> tuple[torch.Tensor, torch.Tensor]:
        check_previous_stage(prev, scene)
        return self._range(scene, (prev.depth.shape[-2], prev.depth.shape[-1]))

    @staticmethod
    def _range(scene: SceneRange, size: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
        B = scene.sweep_min.shape[0]
        return scene.sweep_min.view(-1, 1, 1).expand(B, *size), scene.sweep_max.view(-1, 1, 1).expand(B, *size)

    def extra_repr(self) -> str:
        return f"num_hypotheses={self.num_hypotheses}, inverse_depth={self.inverse_depth}"


class FixedRange(RelativeRange):
    """CasMVSNet's fixed range ``d ± scale · (D_k / 2) · r_k · Δ0``.

    Args:
        num_hypotheses, interval_ratio, clamp: see :class:`RelativeRange`.
        scale: factor of the half-width.

    Example:
        >>> scene = SceneRange.from_depth_values(torch.linspace(425.0, 935.0, 192)[None])
        >>> prev = PreviousStage(torch.full((1, 4, 5), 600.0), None, None)
        >>> lo, hi = FixedRange(32, 2.0, clamp=False).bounds(prev, scene)
        >>> round(float(hi[0, 0, 0] - lo[0, 0, 0]), 3)  # 32 * 2 * (510 / 192)
        170.0
    """

    config_fields: ClassVar[Mapping[str, str]] = {"scale": "fixed_scale"}

    def __init__(self, num_hypotheses: int, interval_ratio: float, *, clamp: bool = True, scale: float = 1.0) -> None:
        super().__init__(num_hypotheses, interval_ratio, clamp=clamp)
        self.scale = scale

    def half_widths(self, prev, scene, size):
        half = stage_interval(self.interval_ratio, scene, prev.depth, self.scale * self.num_hypotheses / 2)
        return half, half

    def extra_repr(self) -> str:
        return f"{super().extra_repr()}, scale={self.scale}"


class VarianceRange(RelativeRange):
    """UCSNet's variance range ``[d - min(d, λσ), d + λσ]`` with ``σ² = Σ_j P_j (L_j - d)²``.

    Args:
        num_hypotheses, interval_ratio, clamp: see :class:`RelativeRange`.
        lam: ``λ`` (1.5 in UCSNet).
        min_half_width: the smallest ``λσ``, in units of the stage interval ``r_k Δ0``, so that a
            peaked distribution never collapses the range to zero width.

    Example:
        >>> scene = SceneRange.from_depth_values(torch.linspace(425.0, 935.0, 192)[None])
        >>> L = torch.linspace(500.0, 700.0, 48).view(1, 48, 1, 1)
        >>> p = torch.full((1, 48, 1, 1), 1 / 48)
        >>> prev = PreviousStage((p * L).sum(1), p, L)
        >>> lo, hi = VarianceRange(32, 2.0, clamp=False).bounds(prev, scene)
        >>> bool(lo < 600 < hi)
        True
    """

    config_fields: ClassVar[Mapping[str, str]] = {"lam": "variance_lambda"}

    def __init__(
        self,
        num_hypotheses: int,
        interval_ratio: float,
        *,
        clamp: bool = True,
        lam: float = 1.5,
        min_half_width: float = 1.0,
    ) -> None:
        super().__init__(num_hypotheses, interval_ratio, clamp=clamp)
        self.lam = lam
        self.min_half_width = min_half_width

    def half_widths(self, prev, scene, size):
        if prev.probability is None or prev.hypotheses is None:
            raise ValueError("VarianceRange needs the previous probability volume and hypotheses")
        hyp = prev.hypotheses
        hyp = hyp.view(*hyp.shape, 1, 1) if hyp.dim() == 2 else hyp
        variance = (prev.probability * (hyp - prev.depth.unsqueeze(1)).square()).sum(1)
        sigma = upsample_map(variance.clamp(min=0).sqrt(), size)
        floor = stage_interval(self.interval_ratio, scene, sigma, self.min_half_width)
        above = torch.maximum(self.lam * sigma, floor)
        below = torch.minimum(upsample_map(prev.depth, size).clamp(min=0), above)
        return below, above

    def extra_repr(self) -> str:
        return f"{super().extra_repr()}, lam={self.lam}, min_half_width={self.min_half_width}"


class LearnedRange(RelativeRange):
    """DDR-Net's learned range ``d ± λ · C`` (paper Eq. 4) from the REM uncertainty ``C``.

    Args:
        num_hypotheses, interval_ratio, clamp: see :class:`RelativeRange`.
        lam: ``λ`` in scene units. ``None`` (default) uses the official half-width
            ``scale · (D_k / 2) · r_k · Δ0 · C``, i.e. ``λ = scale · (D_k / 2) · r_k · Δ0``.
        scale: the factor of the official form (1.5); it does not apply with ``lam`` (another value
            than the default is then an error).

    Example:
        >>> scene = SceneRange.from_depth_values(torch.linspace(425.0, 935.0, 192)[None])
        >>> prev = PreviousStage(torch.full((1, 4, 5), 600.0), None, None, torch.ones(1, 4, 5))
        >>> lo, hi = LearnedRange(32, 2.0, clamp=False).bounds(prev, scene)
        >>> round(float(hi[0, 0, 0] - lo[0, 0, 0]), 3)  # 1.5 * 32 * 2 * (510 / 192)
        255.0
    """

    needs_uncertainty = True
    config_fields: ClassVar[Mapping[str, str]] = {"lam": "range_lambda", "scale": "range_scale"}
    #: DDR-Net's β (paper Eq. 8) of the stages that pass a range on
    REFINED_LOSS_WEIGHTS: ClassVar[tuple[float, ...]] = (3.0, 0.0)

    @classmethod
    def config_preset(cls, num_stages: int) -> Mapping[str, Any]:
        """DDR-Net's ``β = (3, 0)``, cut to the ``num_stages - 1`` stages that pass a range on."""
        return {"refined_loss_weights": cls.REFINED_LOSS_WEIGHTS[: max(num_stages - 1, 0)]}

    def __init__(
        self,
        num_hypotheses: int,
        interval_ratio: float,
        *,
        clamp: bool = True,
        lam: Optional[float] = None,
        scale: float = 1.5,
    ) -> None:
        super().__init__(num_hypotheses, interval_ratio, clamp=clamp)
        if lam is not None and scale != 1.5:
            raise ValueError(f"`scale` does not apply with `lam` (lam={lam!r} is the half-width), got scale={scale!r}")
        self.lam = lam
        self.scale = scale

    def half_widths(self, prev, scene, size):
        if prev.uncertainty is None:
            raise ValueError("LearnedRange needs the previous stage's REM uncertainty `C`, got None")
        uncertainty = upsample_map(prev.uncertainty, size)
        if self.lam is not None:
            half = self.lam * uncertainty
            return half, half
        # The official code forms the two sides in different orders; keep both for bitwise parity.
        D, r = self.num_hypotheses, self.interval_ratio
        below = D / 2 * uncertainty * stage_interval(r, scene, uncertainty) * self.scale
        above = stage_interval(r, scene, uncertainty, D / 2) * uncertainty * self.scale
        return below, above

    def extra_repr(self) -> str:
        return f"{super().extra_repr()}, lam={self.lam}, scale={self.scale}"
