"""The frozen configuration of :class:`mvsblocks.models.DDRNet`."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Optional

from mvsblocks._checks import check_choice
from mvsblocks.cost.volume import AGGREGATIONS

__all__ = ["CLAMP_POLICIES", "DDRNetConfig"]

CLAMP_POLICIES = ("always", "official", "never")


@dataclass(frozen=True)
class DDRNetConfig:
    """Settings of the reference DDR-Net; every sequence is a tuple with one entry per stage.

    Attributes:
        num_hypotheses: ``D_k`` per stage (paper: 48, 32, 8).
        interval_ratios: ``r_k`` per stage (4, 2, 1).
        sampler: ``"learned"`` (DDR-Net, REM + Eq. 4), ``"fixed"`` (CasMVSNet) or ``"variance"`` (UCSNet).
        range_scale: the learned range's half-width is ``range_scale · (D_k/2) · r_k · Δ0 · C`` (1.5),
            and the fixed range's is ``(D_k/2) · r_k · Δ0`` times ``fixed_scale``.
        range_lambda: an absolute ``λ`` in scene units for the learned range (overrides ``range_scale``).
        fixed_scale: factor of the fixed range's half-width.
        variance_lambda: ``λ`` of the variance range.
        clamp: ``"always"`` clamps every stage's range to the scene bounds (default for new models);
            ``"official"`` only the second stage's (the official DDR-Net); ``"never"`` none (CasMVSNet).
        depth_loss_weights: ``α_k`` (0.5, 1, 2).
        refined_loss_weights: ``β_k`` (3, 0).
        feature_channels: FPN base width (8 → 32/16/8 channels).
        regularizer_channels: 3D U-Net base width per stage (8, 8, 8).
        rem_channels: REM base width (8 → 16/32/32/16).
        rem_plain_last: REM's last layer is a plain conv, so ``C ∈ (0, 1)`` instead of ``[0.5, 1)``.
        aggregation: ``"variance"`` or ``"groupwise_correlation"`` (then ``groups`` per stage apply).
        groups: group count per stage for group-wise correlation.
        inverse_depth: sample the first stage uniformly in inverse depth.
        first_item_only: take ``Δ0`` and the clamp bounds from batch item 0 (official behaviour).
        align_corners: integer pixel centres in the warp (``False``: official code under torch >= 1.3).
        soft_temperature: soft clamp window of the refined depth (``None``: the official hard clamp).
        clamp_eps: ``eps`` of the refined depth (1e-10).
    """

    num_hypotheses: tuple[int, ...] = (48, 32, 8)
    interval_ratios: tuple[float, ...] = (4.0, 2.0, 1.0)
    sampler: str = "learned"
    range_scale: float = 1.5
    range_lambda: Optional[float] = None
    fixed_scale: float = 1.0
    variance_lambda: float = 1.5
    clamp: str = "always"
    depth_loss_weights: tuple[float, ...] = (0.5, 1.0, 2.0)
    refined_loss_weights: tuple[float, ...] = (3.0, 0.0)
    feature_channels: int = 8
    regularizer_channels: tuple[int, ...] = (8, 8, 8)
    rem_channels: int = 8
    rem_plain_last: bool = False
    aggregation: str = "variance"
    groups: tuple[int, ...] = (8, 8, 4)
    inverse_depth: bool = False
    first_item_only: bool = False
    align_corners: bool = True
    soft_temperature: Optional[float] = None
    clamp_eps: float = 1e-10

    def __post_init__(self) -> None:
        for name in (
            "num_hypotheses",
            "interval_ratios",
            "depth_loss_weights",
            "refined_loss_weights",
            "regularizer_channels",
            "groups",
        ):
            value = getattr(self, name)
            if not isinstance(value, tuple):
                object.__setattr__(self, name, tuple(value))
        n = len(self.num_hypotheses)
        if n < 1:
            raise ValueError("`num_hypotheses` must hold at least one stage")
        for name in ("interval_ratios", "regularizer_channels"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"`{name}` must have one entry per stage ({n}), got {getattr(self, name)}")
        if self.aggregation == "groupwise_correlation" and len(self.groups) != n:
            raise ValueError(f"`groups` must have one entry per stage ({n}), got {self.groups}")
        for d in self.num_hypotheses:
            if d < 2 or d % 8:
                raise ValueError(
                    f"`num_hypotheses` entries must be multiples of 8 (3D U-Net), got {self.num_hypotheses}"
                )
        check_choice(self.sampler, "sampler", ("learned", "fixed", "variance"))
        check_choice(self.clamp, "clamp", CLAMP_POLICIES)
        check_choice(self.aggregation, "aggregation", AGGREGATIONS)

    @property
    def num_stages(self) -> int:
        """``N``, the number of stages."""
        return len(self.num_hypotheses)

    @property
    def stage_scales(self) -> tuple[float, ...]:
        """Resolution of each stage relative to the image: ``(1/4, 1/2, 1)`` for three stages."""
        return tuple(1.0 / 2 ** (self.num_stages - 1 - k) for k in range(self.num_stages))

    @property
    def size_multiple(self) -> int:
        """Image heights and widths must be multiples of this (``8 · 2^(N-1)``, 32 for three stages)."""
        return 8 * 2 ** (self.num_stages - 1)

    @property
    def uses_rem(self) -> bool:
        """Whether stages ``1 .. N-1`` carry a REM (only the learned sampler needs it)."""
        return self.sampler == "learned"

    def clamp_stage(self, stage: int) -> bool:
        """Whether stage ``stage`` (0-based) clamps its range to the scene bounds."""
        if self.clamp == "always":
            return True
        if self.clamp == "official":
            return stage == 1
        return False

    def replace(self, **changes: Any) -> DDRNetConfig:
        """A copy with ``changes`` applied (the config is frozen)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def official_ddrnet(cls, **changes: Any) -> DDRNetConfig:
        """Settings that reproduce the official DDR-Net (Tangshengku/DDR-Net) arithmetic."""
        return cls(clamp="official", first_item_only=True, **changes)

    @classmethod
    def official_casmvsnet(cls, **changes: Any) -> DDRNetConfig:
        """Settings that reproduce the official CasMVSNet (alibaba/cascade-stereo) arithmetic."""
        return cls(sampler="fixed", clamp="never", first_item_only=True, refined_loss_weights=(), **changes)
