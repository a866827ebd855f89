"""The frozen configuration of :class:`mvsblocks.models.DDRNet`.

Every field but ``sampler_options`` is a :func:`mvsblocks.settings.setting` (its help text is the
``mvsblocks train`` flag's help, the ``docs/training.md`` row and the ``Attributes`` entry below).

``__post_init__`` derives the fields left unset (``None``): first the sampler's preset
(:meth:`mvsblocks.ranges.DepthRangeSampler.config_preset`: ``refined_loss_weights`` is DDR-Net's
``β = (3, 0)`` for a sampler that reads the REM uncertainty, ``()`` otherwise), then the per-stage
fields from ``N = len(num_hypotheses)``, aligned on the last stage: ``interval_ratios`` ``2^(N-1-k)``,
``depth_loss_weights`` ``2 / 2^(N-1-k)``, ``regularizer_channels`` 8, ``groups`` 8 and 4 at the last.
An explicit per-stage value of the wrong length is an error; :meth:`DDRNetConfig.replace` derives the
derived fields again (``config.replace(num_hypotheses=(32, 8))`` is a two-stage config).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Optional

from mvsblocks.cost.volume import AGGREGATIONS
from mvsblocks.models.config_rules import RULE, check_rule, ruled, stage_defaults
from mvsblocks.ranges.registry import SAMPLERS, sampler_names
from mvsblocks.settings import documented, field_choices, setting
from mvsblocks.validation import check_choice

__all__ = ["DDRNetConfig"]

CLAMP_POLICIES = ("always", "official", "never")


def _sampler_options(sampler: str, options: Optional[Mapping[str, Any]]) -> Optional[dict[str, Any]]:
    """``options`` as a dict (a copy), refused unless every key is a keyword option of the sampler."""
    if options is None:
        return None
    if not isinstance(options, Mapping):
        raise TypeError(f"`sampler_options` must be a mapping {{option: value}} or None, got {type(options).__name__}")
    accepted = SAMPLERS[sampler].option_names()
    for key in options:
        if key not in accepted:
            raise ValueError(
                f"`sampler_options` has {key!r}, which is no option of sampler={sampler!r} "
                f"({SAMPLERS[sampler].__name__}); its options are {sorted(accepted)}"
            )
    return dict(options)


@documented
@dataclass(frozen=True)
class DDRNetConfig:
    """Settings of the reference DDR-Net; every sequence is a tuple with one entry per stage.

    Example:
        >>> config = DDRNetConfig(num_hypotheses=(16, 8, 8))
        >>> config.num_stages, config.uses_rem, config.size_multiple
        (3, True, 32)
        >>> DDRNetConfig.official_casmvsnet().sampler_kwargs(), DDRNetConfig(sampler="fixed").refined_loss_weights
        ({'scale': 1.0}, ())
        >>> two = DDRNetConfig(num_hypotheses=(32, 8))  # every other per-stage field derived for two stages
        >>> two.interval_ratios, two.depth_loss_weights, two.refined_loss_weights
        ((2.0, 1.0), (1.0, 2.0), (3.0,))
    """

    num_hypotheses: tuple[int, ...] = ruled(
        setting((48, 32, 8), "D_k, hypotheses per stage (multiples of 8)."), "hypotheses", "all"
    )
    interval_ratios: Optional[tuple[float, ...]] = ruled(
        setting(None, "r_k, the interval ratio per stage (default: 2^(N-1-k), 4 2 1 for three stages)."),
        "positive",
        "all",
    )
    sampler: str = setting(
        "learned",
        "Next-stage range: DDR-Net's REM range, CasMVSNet's fixed range or UCSNet's variance range.",
        choices=sampler_names,
    )
    range_scale: float = ruled(
        setting(1.5, "Learned range half-width range_scale · (D_k/2) · r_k · Δ0 · C."), "positive", None
    )
    range_lambda: Optional[float] = ruled(
        setting(None, "An absolute λ in scene units for the learned range (overrides range_scale)."),
        "positive",
        None,
        optional=True,
    )
    fixed_scale: float = ruled(
        setting(1.0, "Factor of the fixed range's half-width (D_k/2) · r_k · Δ0."), "positive", None
    )
    variance_lambda: float = ruled(setting(1.5, "λ of the variance range."), "positive", None)
    clamp: str = setting(
        "always",
        "Clamp the ranges to the scene bounds at every stage, only at stage 2 (the official DDR-Net), "
        "or never (CasMVSNet).",
        choices=CLAMP_POLICIES,
    )
    depth_loss_weights: Optional[tuple[float, ...]] = ruled(
        setting(None, "α_k, depth-loss weight per stage (default: 2 / 2^(N-1-k), 0.5 1 2 for three stages)."),
        "positive",
        "all",
    )
    refined_loss_weights: Optional[tuple[float, ...]] = ruled(
        setting(
            None,
            "β_k, clamp-refined loss weight per stage, missing entries count as 0 (default: the sampler's "
            "preset, 3 0 for the learned range and none for the others).",
            nargs="*",
        ),
        "nonnegative",
        "ranges",
    )
    feature_channels: int = ruled(setting(8, "FPN base width (8 gives 32/16/8 channels)."), "positive_int", None)
    regularizer_channels: Optional[tuple[int, ...]] = ruled(
        setting(None, "3D U-Net base width per stage (default: 8 at every stage)."), "positive_int", "all"
    )
    rem_channels: int = ruled(setting(8, "REM base width (8 gives 16/32/32/16)."), "positive_int", None)
    rem_plain_last: bool = setting(False, "REM ends in a plain conv, so C lies in (0, 1) instead of [0.5, 1).")
    aggregation: str = setting("variance", "Cost aggregation.", choices=AGGREGATIONS)
    groups: Optional[tuple[int, ...]] = ruled(
        setting(
            None,
            "Groups per stage of the group-wise correlation, only with that aggregation "
            "(default: 8 per stage and 4 at the last, 8 8 4 for three stages).",
        ),
        "positive_int",
        "all",
    )
    inverse_depth: bool = setting(False, "Sample the first stage uniformly in inverse depth.")
    first_item_only: bool = setting(False, "Take Δ0 and the clamp bounds from batch item 0 (the official behaviour).")
    align_corners: bool = setting(
        True, "Integer pixel centres in the warp (off: the official code under torch >= 1.3)."
    )
    soft_temperature: Optional[float] = ruled(
        setting(
            None, "Soft clamp window of the refined depth, in hypothesis spacings (unset: the official hard clamp)."
        ),
        "positive",
        None,
        optional=True,
    )
    clamp_eps: float = ruled(setting(1e-10, "eps of the clamp-refined depth."), "positive", None)
    #: the sampler's own constructor options, ``{argument: value}``, over those the fields above supply
    #: (:meth:`sampler_kwargs`); not a command-line flag
    sampler_options: Optional[Mapping[str, Any]] = None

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
        self._refuse_what_does_not_apply()
        derived = self._derive(len(self.num_hypotheses))
        for name, value in derived.items():
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_derived", frozenset(derived))
        for f in dataclasses.fields(self):
            if RULE in f.metadata:
                check_rule(f.name, getattr(self, f.name), f.metadata[RULE], len(self.num_hypotheses))
        object.__setattr__(self, "sampler_options", _sampler_options(self.sampler, self.sampler_options))

    def _refuse_what_does_not_apply(self) -> None:
        default_groups = stage_defaults(len(self.num_hypotheses))["groups"]
        if self.groups not in (None, default_groups) and self.aggregation != "groupwise_correlation":
            raise ValueError(
                f"`groups` applies only to aggregation='groupwise_correlation', got groups={self.groups!r} "
                f"with aggregation={self.aggregation!r}"
            )
        sampler = SAMPLERS[self.sampler]
        supplied = set(sampler.config_fields.values())
        for name in ("range_lambda",):  # the sampler fields that are unset by default
            if getattr(self, name) is not None and name not in supplied:
                raise ValueError(
                    f"`{name}` does not apply to sampler={self.sampler!r} (it sets {sorted(supplied) or 'no field'})"
                )

    def _derive(self, num_stages: int) -> dict[str, Any]:
        """The values of the unset (``None``) fields: the sampler's preset, then the per-stage defaults."""
        derived: dict[str, Any] = {}
        names = {f.name for f in dataclasses.fields(self)}
        for name, value in SAMPLERS[self.sampler].config_preset(num_stages).items():
            if name not in names:
                raise ValueError(f"sampler {self.sampler!r} presets `{name}`, which is no DDRNetConfig field")
            if getattr(self, name) is None:
                derived[name] = tuple(value) if isinstance(value, list) else value
        for name, value in stage_defaults(num_stages).items():
            if getattr(self, name) is None and name not in derived:
                derived[name] = value
        return derived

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

    def sampler_kwargs(self) -> dict[str, Any]:
        """The constructor options of the configured sampler: from this config's fields, then ``sampler_options``."""
        kwargs = {arg: getattr(self, name) for arg, name in SAMPLERS[self.sampler].config_fields.items()}
        return {**kwargs, **(self.sampler_options or {})}

    def clamp_stage(self, stage: int) -> bool:
        """Whether stage ``stage`` (0-based) clamps its range to the scene bounds."""
        if self.clamp == "always":
            return True
        if self.clamp == "official":
            return stage == 1
        return False

    def replace(self, **changes: Any) -> DDRNetConfig:
        """A copy with ``changes`` applied (the config is frozen); the fields that were derived are derived again."""
        derived = {name: None for name in getattr(self, "_derived", ()) if name not in changes}
        if "sampler" in changes and "sampler_options" not in changes:
            derived["sampler_options"] = None  # another sampler takes other options
        return dataclasses.replace(self, **derived, **changes)

    @classmethod
    def official_ddrnet(cls, **changes: Any) -> DDRNetConfig:
        """Settings that reproduce the official DDR-Net (Tangshengku/DDR-Net) arithmetic."""
        return cls(clamp="official", first_item_only=True, **changes)

    @classmethod
    def official_casmvsnet(cls, **changes: Any) -> DDRNetConfig:
        """Settings that reproduce the official CasMVSNet (alibaba/cascade-stereo) arithmetic."""
        return cls(sampler="fixed", clamp="never", first_item_only=True, **changes)
