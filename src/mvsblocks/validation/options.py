"""Checks of plain option values (numbers, image sizes), raising the typed errors of :mod:`mvsblocks.validation`.

The settings dataclasses (:class:`~mvsblocks.apps.training.TrainConfig`, the command's options) call these in
``__post_init__``, so a bad value is refused where the configuration is made, before anything is read
or written. Each raises :class:`~mvsblocks.validation.RangeError` (a ``ValueError``) whose message names
the option in backticks and whose ``argument`` is its field name; the command line reports it after the
option's flag (:class:`mvsblocks.apps.cli.options.OptionError`, ``--height: `height` must be ...``).

Example:
    >>> check_number(0.5, "val_fraction", low=0, high=1)
    >>> check_number(float("nan"), "lr", low=0)
    Traceback (most recent call last):
    ...
    mvsblocks.validation.RangeError: `lr` must be a finite number > 0, got nan
    >>> check_size_multiple(100, "height", 32)
    Traceback (most recent call last):
    ...
    mvsblocks.validation.RangeError: `height` must be a multiple of 32, e.g. 96 or 128; got 100
    >>> check_size_multiples({"height": 64, "width": 96}, 32)
    >>> check_size_multiples({"height": 100, "width": 20}, 32)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    mvsblocks.validation.RangeError: `height` must be a multiple of 32, ... got 100; `width` must be a ... got 20
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Optional

from mvsblocks.validation import RangeError

__all__ = ["check_number", "check_size_multiple", "check_size_multiples"]


def _interval(low: Optional[float], high: Optional[float], low_closed: bool, high_closed: bool) -> str:
    if low is not None and high is not None:
        return f"in {'[' if low_closed else '('}{low:g}, {high:g}{']' if high_closed else ')'}"
    if low is not None:
        return f"{'>=' if low_closed else '>'} {low:g}"
    if high is not None:
        return f"{'<=' if high_closed else '<'} {high:g}"
    return ""


def check_number(
    value: Any,
    name: str,
    *,
    low: Optional[float] = None,
    high: Optional[float] = None,
    low_closed: bool = False,
    high_closed: bool = False,
) -> None:
    """Raise :class:`~mvsblocks.validation.RangeError` unless ``value`` is a finite real number in the interval.

    A bool is not a number here.

    Args:
        value: the option's value.
        name: the option's name (field name), quoted in the message.
        low, high: the bounds (``None``: unbounded); open unless ``low_closed`` / ``high_closed``.
    """
    inside = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if inside and low is not None:
        inside = value >= low if low_closed else value > low
    if inside and high is not None:
        inside = value <= high if high_closed else value < high
    if not inside:
        where = _interval(low, high, low_closed, high_closed)
        expected = f"a finite number{' ' + where if where else ''}"
        raise RangeError(f"`{name}` must be {expected}, got {value!r}", argument=name, expected=expected, got=value)


def check_size_multiple(value: Any, name: str, multiple: int, part: str = "") -> None:
    """Raise :class:`~mvsblocks.validation.RangeError` unless ``value`` is a positive multiple of ``multiple``.

    The message suggests the nearest valid sizes.

    Args:
        value: an image height or width.
        name: the option's name, quoted in the message; ``part`` follows it (e.g. ``" H"``).
        multiple: what the network needs (:attr:`mvsblocks.models.DDRNetConfig.size_multiple`).
    """
    problem = _size_problem(value, name, multiple, part)
    if problem:
        raise RangeError(problem, argument=name, expected=f"a multiple of {multiple}", got=value)


def check_size_multiples(sizes: Mapping[str, Any], multiple: int) -> None:
    """Like :func:`check_size_multiple` for several sizes at once; one error names every bad one.

    Args:
        sizes: ``{option name: value}``, e.g. ``{"height": 100, "width": 20}``.
        multiple: what the network needs.
    """
    bad = {name: value for name, value in sizes.items() if _size_problem(value, name, multiple)}
    if bad:
        problems = "; ".join(_size_problem(value, name, multiple) for name, value in bad.items())
        raise RangeError(problems, argument=next(iter(bad)), expected=f"a multiple of {multiple}", got=bad)


def _size_problem(value: Any, name: str, multiple: int, part: str = "") -> str:
    """The message of a size that is not a positive multiple of ``multiple`` (empty when it is one)."""
    if isinstance(value, int) and not isinstance(value, bool) and value >= multiple and value % multiple == 0:
        return ""
    below = value // multiple * multiple if isinstance(value, (int, float)) and math.isfinite(value) else 0
    nearest = [s for s in (int(below), int(below) + multiple) if s >= multiple] or [multiple, 2 * multiple]
    return f"`{name}`{part} must be a multiple of {multiple}, e.g. {' or '.join(map(str, nearest))}; got {value!r}"
