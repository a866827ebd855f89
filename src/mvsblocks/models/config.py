"""The frozen configuration of :class:`mvsblocks.models.DDRNet`.

Every field is a :func:`mvsblocks.settings.setting`: its help text is the ``--flag`` help of
``mvsblocks train``, the row of the options table in ``docs/training.md`` and the ``Attributes`` entry
below; ``sampler`` takes its choices from the sampler registry (:mod:`mvsblocks.ranges.registry`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable, Optional

from mvsblocks._checks import check_choice
from mvsblocks.cost.volume import AGGREGATIONS
from mvsblocks.ranges.registry import SAMPLERS, sampler_names
from mvsblocks.settings import documented, field_choices, setting

__all__ = ["CLAMP_POLICIES", "DDRNetConfig"]

CLAMP_POLICIES = ("always", "official", "never")

_RULE = "mvsblocks.models.config.rule"  # a field's value rule, read by DDRNetConfig.__post_init__


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _positive(value: Any) -> bool:
    return _is_number(value) and value > 0


def _nonnegative(value: Any) -> bool:
    return _is_number(value) and value >= 0


def _positive_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 1


def _hypotheses(value: Any) -> bool:
    return _positive_int(value) and value % 8 == 0


#: rule name → (test of one value, what the message says it must be)
_RULES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "positive": (_positive, "a finite number > 0"),
    "nonnegative": (_nonnegative, "a finite number >= 0"),
    "positive_int": (_positive_int, "an integer >= 1"),
    "hypotheses": (_hypotheses, "a positive integer among the multiples of 8 (the 3D U-Net halves D three times)"),
}


def _ruled(field: Any, rule: str, per_stage: Optional[str] = None, optional: bool = False) -> Any:
    """Attach a value rule to a :func:`setting` field.

    ``per_stage``: ``"all"`` (one entry per stage), ``"ranges"`` (at most one per stage that passes a
    range on, i.e. ``num_stages - 1``) or ``None`` (a scalar); ``optional``: ``None`` is allowed.
    """
    metadata = {**field.metadata, _RULE: (rule, per_stage, optional)}
    return dataclasses.field(default=field.default, metadata=metadata)


def _check_rule(name: str, value: Any, rule: tuple[str, Optional[str], bool], num_stages: int) -> None:
    kind, per_stage, optional = rule
    if value is None and optional:
        return
    test, must = _RULES[kind]
    if per_stage is None:
        if not test(value):
            raise ValueError(f"`{name}` must be {must}{' or None' if optional else ''}, got {value!r}")
        return
    if not isinstance(value, tuple):
        raise ValueError(f"`{name}` must be a tuple with one entry per stage, got {value!r}")
    bad = [v for v in value if not test(v)]
    if bad:
        raise ValueError(f"`{name}` entries must each be {must}, got {value!r}")
    if per_stage == "all" and len(value) != num_stages:
        raise ValueError(f"`{name}` must have one entry per stage ({num_stages}), got {len(value)}: {value!r}")
    if per_stage == "ranges" and len(value) > num_stages - 1:
        raise ValueError(
            f"`{name}` may have at most one entry per stage that passes a range on ({num_stages - 1}; "
            f"missing entries count as 0), got {len(value)}: {value!r}"
        )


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

    num_hypotheses: tuple[int, ...] = _ruled(
        setting((48, 32, 8), "D_k, hypotheses per stage (multiples of 8)."), "hypotheses", "all"
    )
    interval_ratios: tuple[float, ...] = _ruled(
        setting((4.0, 2.0, 1.0), "r_k, the interval ratio per stage."), "positive", "all"
    )
    sampler: str = setting(
        "learned",
        "Next-stage range: DDR-Net's REM range, CasMVSNet's fixed range or UCSNet's variance range.",
        choices=sampler_names,
    )
    range_scale: float = _ruled(
        setting(1.5, "Learned range half-width range_scale · (D_k/2) · r_k · Δ0 · C."), "positive", None
    )
    range_lambda: Optional[float] = _ruled(
        setting(None, "An absolute λ in scene units for the learned range (overrides range_scale)."),
        "positive",
        None,
        optional=True,
    )
    fixed_scale: float = _ruled(
        setting(1.0, "Factor of the fixed range's half-width (D_k/2) · r_k · Δ0."), "positive", None
    )
    variance_lambda: float = _ruled(setting(1.5, "λ of the variance range."), "positive", None)
    clamp: str = setting(
        "always",
        "Clamp the ranges to the scene bounds at every stage, only at stage 2 (the official DDR-Net), "
        "or never (CasMVSNet).",
        choices=CLAMP_POLICIES,
    )
    depth_loss_weights: tuple[float, ...] = _ruled(
        setting((0.5, 1.0, 2.0), "α_k, depth-loss weight per stage."), "positive", "all"
    )
    refined_loss_weights: tuple[float, ...] = _ruled(
        setting((3.0, 0.0), "β_k, clamp-refined loss weight per stage (missing entries count as 0).", nargs="*"),
        "nonnegative",
        "ranges",
    )
    feature_channels: int = _ruled(setting(8, "FPN base width (8 gives 32/16/8 channels)."), "positive_int", None)
    regularizer_channels: tuple[int, ...] = _ruled(
        setting((8, 8, 8), "3D U-Net base width per stage."), "positive_int", "all"
    )
    rem_channels: int = _ruled(setting(8, "REM base width (8 gives 16/32/32/16)."), "positive_int", None)
    rem_plain_last: bool = setting(False, "REM ends in a plain conv, so C lies in (0, 1) instead of [0.5, 1).")
    aggregation: str = setting("variance", "Cost aggregation.", choices=AGGREGATIONS)
    groups: tuple[int, ...] = _ruled(
        setting((8, 8, 4), "Groups per stage of the group-wise correlation."), "positive_int", "all"
    )
    inverse_depth: bool = setting(False, "Sample the first stage uniformly in inverse depth.")
    first_item_only: bool = setting(False, "Take Δ0 and the clamp bounds from batch item 0 (the official behaviour).")
    align_corners: bool = setting(
        True, "Integer pixel centres in the warp (off: the official code under torch >= 1.3)."
    )
    soft_temperature: Optional[float] = _ruled(
        setting(
            None, "Soft clamp window of the refined depth, in hypothesis spacings (unset: the official hard clamp)."
        ),
        "positive",
        None,
        optional=True,
    )
    clamp_eps: float = _ruled(setting(1e-10, "eps of the clamp-refined depth."), "positive", None)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, list):
                object.__setattr__(self, f.name, tuple(value))
            choices = field_choices(f)
            if choices is not None:
                check_choice(getattr(self, f.name), f.name, choices)
        if not isinstance(self.num_hypotheses, tuple) or len(self.num_hypotheses) < 1:
            raise ValueError(f"`num_hypotheses` must hold at least one stage, got {self.num_hypotheses!r}")
        for f in dataclasses.fields(self):
            if _RULE in f.metadata:
                _check_rule(f.name, getattr(self, f.name), f.metadata[_RULE], len(self.num_hypotheses))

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
