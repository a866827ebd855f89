"""The one registry of next-stage range samplers: names → classes.

:class:`mvsblocks.models.DDRNetConfig` validates ``sampler`` against it, ``mvsblocks train --sampler``
takes its choices from it and the docs list it, so a sampler registered here is usable everywhere. Any
:class:`mvsblocks.ranges.DepthRangeSampler` subclass may be registered; its own options go into
``DDRNetConfig(sampler_options={...})``.

Example:
    >>> sampler_names()[:3]
    ('learned', 'fixed', 'variance')
    >>> make_sampler("fixed", 32, 2.0, clamp=False, scale=0.5)
    FixedRange(num_hypotheses=32, interval_ratio=2.0, clamp=False, scale=0.5)
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from mvsblocks.ranges.sampler_base import DepthRangeSampler
from mvsblocks.ranges.samplers import FixedRange, LearnedRange, VarianceRange
from mvsblocks.validation import check_choice

__all__ = ["SAMPLERS", "make_sampler", "register_sampler", "sampler_names", "unregister_sampler"]

_REGISTRY: dict[str, type[DepthRangeSampler]] = {
    "learned": LearnedRange,  # DDR-Net: REM uncertainty, paper Eq. 4
    "fixed": FixedRange,  # CasMVSNet
    "variance": VarianceRange,  # UCSNet
}

_BUILTIN = tuple(_REGISTRY)

#: read-only view of the registry, ``{name: sampler class}``
SAMPLERS: Mapping[str, type[DepthRangeSampler]] = MappingProxyType(_REGISTRY)


def sampler_names() -> tuple[str, ...]:
    """The registered sampler names, in registration order."""
    return tuple(_REGISTRY)


def register_sampler(name: str, cls: type[DepthRangeSampler]) -> None:
    """Register a :class:`DepthRangeSampler` subclass under ``name``.

    Its constructor takes ``num_hypotheses`` first; ``interval_ratio`` and ``clamp`` are passed when it
    takes them, and its other keyword arguments are its options (``DDRNetConfig.sampler_options``).

    Raises:
        TypeError: ``name`` is no string or ``cls`` no :class:`DepthRangeSampler` subclass.
        ValueError: ``name`` is empty or already names another class.

    Example:
        >>> from mvsblocks.ranges import FixedRange
        >>> class Wide(FixedRange):
        ...     pass
        >>> register_sampler("wide-doc", Wide); "wide-doc" in sampler_names()
        True
        >>> unregister_sampler("wide-doc")  # e.g. to register a redefined class again
    """
    if not isinstance(name, str):
        raise TypeError(f"`name` must be a string, got {type(name).__name__}")
    if not name:
        raise ValueError("`name` must be a non-empty string")
    if not (isinstance(cls, type) and issubclass(cls, DepthRangeSampler)) or inspect.isabstract(cls):
        raise TypeError(f"`cls` must be a concrete DepthRangeSampler subclass, got {cls!r}")
    if name in _REGISTRY and _REGISTRY[name] is not cls:
        raise ValueError(f"a sampler named {name!r} is already registered ({_REGISTRY[name].__name__})")
    _REGISTRY[name] = cls


def unregister_sampler(name: str) -> None:
    """Remove the sampler registered as ``name`` (the built-in ``learned``, ``fixed`` and ``variance`` stay).

    Raises:
        ValueError: ``name`` is a built-in sampler or names no registered sampler.

    Example:
        >>> from mvsblocks.ranges import FixedRange
        >>> register_sampler("tmp-doc", type("Tmp", (FixedRange,), {}))
        >>> unregister_sampler("tmp-doc"); "tmp-doc" in sampler_names()
        False
    """
    if name in _BUILTIN:
        raise ValueError(f"`name` {name!r} is a built-in sampler; it cannot be unregistered")
    if name not in _REGISTRY:
        raise ValueError(f"`name` {name!r} names no registered sampler; registered: {sampler_names()}")
    del _REGISTRY[name]


def make_sampler(
    name: str, num_hypotheses: int, interval_ratio: float, *, clamp: bool = True, **options: Any
) -> DepthRangeSampler:
    """Build the sampler registered as ``name`` for one stage.

    Args:
        name: a registered name (:func:`sampler_names`).
        num_hypotheses: ``D_k``.
        interval_ratio: ``r_k`` (passed when the sampler's constructor takes it).
        clamp: clamp the range to the scene bounds (passed when the constructor takes it).
        **options: the sampler's own options (e.g. ``scale`` of :class:`FixedRange`).

    Raises:
        ValueError: an unknown name, or an option the sampler does not take (named, with the valid ones).
    """
    check_choice(name, "sampler", _REGISTRY)
    cls = _REGISTRY[name]
    accepted = cls.option_names()
    unknown = sorted(set(options) - accepted)
    if unknown:
        raise ValueError(
            f"sampler {name!r} ({cls.__name__}) takes no option {unknown[0]!r}; its options are {sorted(accepted)}"
        )
    parameters = inspect.signature(cls.__init__).parameters
    stage = {"interval_ratio": interval_ratio, "clamp": clamp}
    stage = {key: value for key, value in stage.items() if key in parameters}
    return cls(num_hypotheses, **stage, **options)
