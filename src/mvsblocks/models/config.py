"""The frozen configuration of :class:`mvsblocks.models.DDRNet`.

Every field is a :func:`mvsblocks.settings.setting`: its help text is the ``--flag`` help of
``mvsblocks train``, the row of the options table in ``docs/training.md`` and the ``Attributes`` entry
below; ``sampler`` takes its choices from the sampler registry (:mod:`mvsblocks.ranges.registry`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Optional

from mvsblocks._checks import check_choice
from mvsblocks.cost.volume import AGGREGATIONS
from mvsblocks.ranges.registry import SAMPLERS, sampler_names
from mvsblocks.settings import documented, field_choices, setting

__all__ = ["CLAMP_POLICIES", "DDRNetConfig"]

CLAMP_POLICIES = ("always", "official", "never")

_PER_STAGE = ("num_hypotheses", "interval_ratios", "regularizer_channels")


@documented
@dataclass(frozen=True)
class DDRNetConfig:
    """Settings of the reference DDR-Net; every sequence is a tuple with one entry per stage.

    Example:
        >>> config = DDRNetConfig(num_hypotheses=(16, 8, 8))
        >>> config.num_stages, config.uses_rem, config.size_multiple
        (3, True, 32)
        >>> DDRNetConfig.official_casmvsnet().sampler_options()
        {'scale': 1.0}
    """

    num_hypotheses: tuple[int, ...] = setting((48, 32, 8), "D_k, hypotheses per stage (multiples of 8).")
    interval_ratios: tuple[float, ...] = setting((4.0, 2.0, 1.0), "r_k, the interval ratio per stage.")
    sampler: str = setting(
        "learned",
        "Next-stage range: DDR-Net's REM range, CasMVSNet's fixed range or UCSNet's variance range.",
        choices=sampler_names,
    )
    range_scale: float = setting(1.5, "Learned range half-width range_scale · (D_k/2) · r_k · Δ0 · C.")
    range_lambda: Optional[float] = setting(
        None, "An absolute λ in scene units for the learned range (overrides range_scale)."
    )
    fixed_scale: float = setting(1.0, "Factor of the fixed range's half-width (D_k/2) · r_k · Δ0.")
    variance_lambda: float = setting(1.5, "λ of the variance range.")
    clamp: str = setting(
        "always",
        "Clamp the ranges to the scene bounds at every stage, only at stage 2 (the official DDR-Net), "
        "or never (CasMVSNet).",
        choices=CLAMP_POLICIES,
    )
    depth_loss_weights: tuple[float, ...] = setting((0.5, 1.0, 2.0), "α_k, depth-loss weight per stage.")
    refined_loss_weights: tuple[float, ...] = setting(
        (3.0, 0.0), "β_k, clamp-refined loss weight per stage (missing entries count as 0).", nargs="*"
    )
    feature_channels: int = setting(8, "FPN base width (8 gives 32/16/8 channels).")
    regularizer_channels: tuple[int, ...] = setting((8, 8, 8), "3D U-Net base width per stage.")
    rem_channels: int = setting(8, "REM base width (8 gives 16/32/32/16).")
    rem_plain_last: bool = setting(False, "REM ends in a plain conv, so C lies in (0, 1) instead of [0.5, 1).")
    aggregation: str = setting("variance", "Cost aggregation.", choices=AGGREGATIONS)
    groups: tuple[int, ...] = setting((8, 8, 4), "Groups per stage of the group-wise correlation.")
    inverse_depth: bool = setting(False, "Sample the first stage uniformly in inverse depth.")
    first_item_only: bool = setting(False, "Take Δ0 and the clamp bounds from batch item 0 (the official behaviour).")
    align_corners: bool = setting(
        True, "Integer pixel centres in the warp (off: the official code under torch >= 1.3)."
    )
    soft_temperature: Optional[float] = setting(
        None, "Soft clamp window of the refined depth, in hypothesis spacings (unset: the official hard clamp)."
    )
    clamp_eps: float = setting(1e-10, "eps of the clamp-refined depth.")

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, list):
                object.__setattr__(self, f.name, tuple(value))
            choices = field_choices(f)
            if choices is not None:
                check_choice(getattr(self, f.name), f.name, choices)
        n = len(self.num_hypotheses)
        if n < 1:
            raise ValueError("`num_hypotheses` must hold at least one stage")
        for name in _PER_STAGE[1:] + (("groups",) if self.aggregation == "groupwise_correlation" else ()):
            if len(getattr(self, name)) != n:
                raise ValueError(f"`{name}` must have one entry per stage ({n}), got {getattr(self, name)}")
        for d in self.num_hypotheses:
            if d < 2 or d % 8:
                raise ValueError(
                    f"`num_hypotheses` entries must be multiples of 8 (3D U-Net), got {self.num_hypotheses}"
                )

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
        """Whether stages ``1 .. N-1`` carry a REM (samplers that read the uncertainty ``C`` need one)."""
        return SAMPLERS[self.sampler].needs_uncertainty

    def sampler_options(self) -> dict[str, Any]:
        """The constructor options of the configured sampler, read from this config's fields."""
        return {arg: getattr(self, name) for arg, name in SAMPLERS[self.sampler].config_fields.items()}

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
