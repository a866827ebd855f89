"""The value rules and per-stage defaults of :class:`mvsblocks.models.DDRNetConfig`.

A field declared with :func:`ruled` carries a rule (``"positive"``, ``"nonnegative"``, ``"positive_int"`` or
``"hypotheses"``) and how it is indexed by stage; :func:`check_rule` checks a value against it, naming the
field. :func:`stage_defaults` gives the per-stage values the config derives for the fields left unset.

Example:
    >>> stage_defaults(2)["interval_ratios"], stage_defaults(2)["groups"]
    ((2.0, 1.0), (8, 4))
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Optional

__all__ = ["RULE", "check_rule", "ruled", "stage_defaults"]

#: the metadata key of a field's value rule, read by ``DDRNetConfig.__post_init__``
RULE = "mvsblocks.models.config.rule"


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
RULES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "positive": (_positive, "a finite number > 0"),
    "nonnegative": (_nonnegative, "a finite number >= 0"),
    "positive_int": (_positive_int, "an integer >= 1"),
    "hypotheses": (_hypotheses, "a positive integer among the multiples of 8 (the 3D U-Net halves D three times)"),
}


def ruled(field: Any, rule: str, per_stage: Optional[str] = None, optional: bool = False) -> Any:
    """Attach a value rule to a :func:`setting` field.

    ``per_stage``: ``"all"`` (one entry per stage), ``"ranges"`` (at most one per stage that passes a
    range on, i.e. ``num_stages - 1``) or ``None`` (a scalar); ``optional``: ``None`` is allowed.
    """
    metadata = {**field.metadata, RULE: (rule, per_stage, optional or field.default is None)}
    return dataclasses.field(default=field.default, metadata=metadata)


def check_rule(name: str, value: Any, rule: tuple[str, Optional[str], bool], num_stages: int) -> None:
    kind, per_stage, optional = rule
    if value is None and optional:
        return
    test, must = RULES[kind]
    if per_stage is None:
        if not test(value):
            raise ValueError(f"`{name}` must be {must}{' or None' if optional else ''}, got {value!r}")
        return
    if not isinstance(value, tuple):
        raise ValueError(f"`{name}` must be a tuple with one entry per stage ({num_stages}), got {value!r}")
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


def stage_defaults(num_stages: int) -> dict[str, tuple[Any, ...]]:
    """The per-stage defaults of ``num_stages`` stages, aligned on the last (full-resolution) stage."""
    up = [num_stages - 1 - k for k in range(num_stages)]  # halvings from the full resolution
    return {
        "interval_ratios": tuple(float(2**u) for u in up),
        "depth_loss_weights": tuple(2.0 / 2**u for u in up),
        "regularizer_channels": (8,) * num_stages,
        "groups": (8,) * (num_stages - 1) + (4,),
    }
