"""The one registry of next-stage range samplers: names → classes.

:class:`mvsblocks.models.DDRNetConfig` validates ``sampler`` against it, ``mvsblocks train --sampler``
takes its choices from it and the docs list it, so a sampler registered here is usable everywhere.

Example:
    >>> sampler_names()
    ('learned', 'fixed', 'variance')
    >>> make_sampler("fixed", 32, 2.0, clamp=False)
    FixedRange(num_hypotheses=32, interval_ratio=2.0, clamp=False, scale=1.0)
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from mvsblocks._checks import check_choice
from mvsblocks.ranges.sampler_base import RelativeRange
from mvsblocks.ranges.samplers import FixedRange, LearnedRange, VarianceRange

__all__ = ["SAMPLERS", "make_sampler", "register_sampler", "sampler_names"]

_REGISTRY: dict[str, type[RelativeRange]] = {
    "learned": LearnedRange,  # DDR-Net: REM uncertainty, paper Eq. 4
    "fixed": FixedRange,  # CasMVSNet
    "variance": VarianceRange,  # UCSNet
}

#: read-only view of the registry, ``{name: sampler class}``
SAMPLERS: Mapping[str, type[RelativeRange]] = MappingProxyType(_REGISTRY)


def sampler_names() -> tuple[str, ...]:
    """The registered sampler names, in registration order."""
    return tuple(_REGISTRY)


def register_sampler(name: str, cls: type[RelativeRange]) -> None:
    """Register a :class:`RelativeRange` subclass under ``name`` (it must take
    ``(num_hypotheses, interval_ratio, *, clamp, **options)``)."""
    if not (isinstance(cls, type) and issubclass(cls, RelativeRange)):
        raise TypeError(f"`cls` must be a RelativeRange subclass, got {cls!r}")
    if name in _REGISTRY and _REGISTRY[name] is not cls:
        raise ValueError(f"a sampler named {name!r} is already registered ({_REGISTRY[name].__name__})")
    _REGISTRY[name] = cls


def make_sampler(name: str, num_hypotheses: int, interval_ratio: float, *, clamp: bool = True, **options: Any):
    """Build the sampler registered as ``name`` for one stage.

    Args:
        name: a registered name (:func:`sampler_names`).
        num_hypotheses: ``D_k``.
        interval_ratio: ``r_k``.
        clamp: clamp the range to the scene bounds.
        **options: the sampler's own options (e.g. ``scale`` of :class:`FixedRange`).
    """
    check_choice(name, "sampler", _REGISTRY)
    return _REGISTRY[name](num_hypotheses, interval_ratio, clamp=clamp, **options)
