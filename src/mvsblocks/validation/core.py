"""The typed input errors and the global switch of the value checks.

Every error the library raises for a bad argument is one of these types. Each subclasses the builtin
exception that was raised before (``ValueError`` or ``TypeError``), so existing ``except ValueError``
clauses keep working, and each carries the argument's name (``argument``), what was expected
(``expected``) and what was received (``got``):

- :class:`ShapeError` (``ValueError``): a wrong shape, an empty dimension, sizes that disagree;
- :class:`DTypeError` (``TypeError``): not a tensor, or a wrong dtype;
- :class:`DeviceError` (``ValueError``): tensors on two devices;
- :class:`RangeError` (``ValueError``): a value out of its range: not finite, not positive, not
  increasing, a singular matrix, a number outside its interval;
- :class:`ChoiceError` (``ValueError``): an option that is not one of its choices;
- :class:`DataFormatError` (``ValueError``): a malformed data file (every reader of
  :mod:`mvsblocks.io` raises it, naming the file and the line);
- :class:`MissingPathError` (``FileNotFoundError``): an argument names a file or folder that is not there.

**The switch.** Value checks (finite, positive, increasing, invertible, the camera rules) read tensor
values, so they synchronise with the device. :func:`set_checks` turns them off for the whole process,
and :func:`checks` does it for a ``with`` block; shape, dtype and device checks always run (they read
only metadata). Under ``torch.compile`` the value checks are skipped as well (they would break the graph).

Example:
    >>> import torch
    >>> from mvsblocks.validation import check_finite
    >>> with checks(False):
    ...     check_finite(torch.tensor([float("nan")]), "depth")  # skipped
    >>> checks_enabled()
    True
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Optional, Union

import torch

__all__ = [
    "ChoiceError",
    "DTypeError",
    "DataFormatError",
    "DeviceError",
    "InputError",
    "MissingPathError",
    "RangeError",
    "ShapeError",
    "checks",
    "checks_enabled",
    "format_shape",
    "set_checks",
]

_enabled = True


class InputError(Exception):
    """The base of the typed input errors: a bad argument, named in the message and in ``argument``.

    Args:
        message: the whole message (it names the argument in backticks).
        argument: the argument's name, e.g. ``"intrinsics"``.
        expected: what it must be, e.g. ``"(B, V, 3, 3)"`` or ``"strictly positive"``.
        got: what was received, e.g. the shape ``(1, 3, 4)``.
    """

    def __init__(self, message: str, *, argument: Optional[str] = None, expected: Any = None, got: Any = None) -> None:
        super().__init__(message)
        self.argument = argument
        self.expected = expected
        self.got = got


class ShapeError(InputError, ValueError):
    """A tensor of the wrong shape (``expected`` is the pattern, e.g. ``"(B, V, 4, 4)"``; ``got`` the shape)."""


class DTypeError(InputError, TypeError):
    """Not a tensor, or a tensor of the wrong dtype."""


class DeviceError(InputError, ValueError):
    """Tensors that are combined but live on two devices."""


class RangeError(InputError, ValueError):
    """A value outside its valid range: not finite, not positive, not increasing, singular, out of bounds."""


class ChoiceError(InputError, ValueError):
    """An option that is not one of its choices (``expected`` holds the choices)."""


class DataFormatError(InputError, ValueError):
    """A malformed data file; the message names the file and, where it applies, the 1-based line.

    Args:
        path: the file.
        message: what is wrong and what was expected.
        line: the 1-based line number, or ``None`` for binary data or a whole-file problem.

    Attributes:
        path: the file, as a :class:`~pathlib.Path` (``None`` if unknown).
        line: the 1-based line number or ``None``.
        reason: ``message`` without the file and line prefix.

    Example:
        >>> error = DataFormatError("scan1/pair.txt", "expected an integer", line=3)
        >>> str(error), error.line, isinstance(error, ValueError)
        ('scan1/pair.txt: line 3: expected an integer', 3, True)
    """

    def __init__(self, path: Optional[Union[str, os.PathLike]], message: str, line: Optional[int] = None) -> None:
        where = f"{path}: " if path is not None else ""
        if line is not None:
            where += f"line {line}: "
        super().__init__(where + message, argument=None if path is None else str(path), expected=message)
        self.path = None if path is None else Path(path)
        self.line = line
        self.reason = message

    def __reduce__(self):  # picklable (DataLoader workers), although __init__ takes several arguments
        return type(self), (self.path, self.reason, self.line)


class MissingPathError(InputError, FileNotFoundError):
    """An argument names a file or folder that does not exist (``expected`` says which kind).

    Example:
        >>> error = MissingPathError("`gt_depths` must be a folder, got 'gt'", argument="gt_depths")
        >>> isinstance(error, FileNotFoundError), error.argument
        (True, 'gt_depths')
    """


for _error in (InputError, ShapeError, DTypeError, DeviceError, RangeError, ChoiceError, DataFormatError,
               MissingPathError):  # fmt: skip
    _error.__module__ = "mvsblocks.validation"  # where users import them from (tracebacks, pickling)


def set_checks(enabled: bool) -> None:
    """Turn the value checks on or off for the whole process (shape and dtype checks always run).

    Off, the library never reads tensor values to validate them, so it never synchronises with the
    device for that: for measured hot loops on inputs validated once. The default is on.
    """
    global _enabled
    if not isinstance(enabled, bool):
        raise DTypeError(f"`enabled` must be a bool, got {enabled!r}", argument="enabled", expected="bool", got=enabled)
    _enabled = enabled


def checks_enabled() -> bool:
    """Whether the value checks run now: the switch is on and no ``torch.compile`` trace is in progress."""
    return _enabled and not torch.compiler.is_compiling()


@contextmanager
def checks(enabled: bool) -> Iterator[None]:
    """Set the switch for a ``with`` block and restore the previous setting afterwards (also on an error).

    Example:
        >>> with checks(False):
        ...     checks_enabled()
        False
    """
    previous = _enabled
    set_checks(enabled)
    try:
        yield
    finally:
        set_checks(previous)


def format_shape(pattern: Sequence[str]) -> str:
    """Format a shape pattern such as ``["B", "C", "H", "W"]`` as ``(B, C, H, W)``."""
    return "(" + ", ".join(pattern) + ")"
