"""The checks of tensor arguments: type, shape, dtype, device, and values.

Each helper raises a typed error of :mod:`mvsblocks.validation.core` whose message names the argument,
the expected shape (in the library's shape letters B, V, C, D, H, W) and what was received. Shape
patterns are matched by :func:`kornia.core.check.KORNIA_CHECK_SHAPE`.

The value checks (:func:`check_finite`, :func:`check_positive`, :func:`check_increasing`,
:func:`check_invertible`, :func:`check_rules`) read tensor values and therefore synchronise with the
device; they respect the switch (:func:`~mvsblocks.validation.set_checks`) and are skipped under
``torch.compile``. The others read only metadata and always run.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any, NamedTuple, Optional

import torch
from kornia.core.check import KORNIA_CHECK_SHAPE

from mvsblocks.validation.core import (
    ChoiceError,
    DeviceError,
    DTypeError,
    RangeError,
    ShapeError,
    checks_enabled,
    format_shape,
)

__all__ = [
    "Rule",
    "check_choice",
    "check_dim_size",
    "check_finite",
    "check_floating",
    "check_increasing",
    "check_invertible",
    "check_like",
    "check_nonempty",
    "check_positive",
    "check_positive_int",
    "check_real",
    "check_rules",
    "check_same_shape",
    "check_shape",
    "check_tensor",
    "singular",
]


def check_tensor(x: Any, name: str) -> None:
    """Raise :class:`DTypeError` (a ``TypeError``) unless ``x`` is a :class:`torch.Tensor`."""
    if not isinstance(x, torch.Tensor):
        raise DTypeError(
            f"`{name}` must be a torch.Tensor, got {type(x).__name__}",
            argument=name,
            expected="torch.Tensor",
            got=type(x).__name__,
        )


def check_shape(x: Any, name: str, *patterns: Sequence[str]) -> None:
    """Raise :class:`ShapeError` (a ``ValueError``) unless ``x`` matches one of the shape ``patterns``.

    A pattern entry made of digits must equal that dimension; any other entry (``"B"``) matches any
    size; ``"*"`` matches any number of leading dimensions.

    Example:
        >>> check_shape(torch.ones(2, 5), "depth_hypotheses", ["B", "D", "H", "W"])
        Traceback (most recent call last):
        ...
        mvsblocks.validation.ShapeError: `depth_hypotheses` must have shape (B, D, H, W), got (2, 5)
    """
    check_tensor(x, name)
    for pattern in patterns:
        if KORNIA_CHECK_SHAPE(x, list(pattern), raises=False):
            return
    expected = " or ".join(format_shape(p) for p in patterns)
    raise ShapeError(
        f"`{name}` must have shape {expected}, got {tuple(x.shape)}",
        argument=name,
        expected=expected,
        got=tuple(x.shape),
    )


def check_dim_size(x: torch.Tensor, name: str, dim: int, size: int, letter: str, other: str) -> None:
    """Raise :class:`ShapeError` unless ``x.shape[dim] == size`` (a size shared with argument ``other``)."""
    if x.shape[dim] != size:
        raise ShapeError(
            f"`{name}` has {letter}={x.shape[dim]} at dim {dim} but `{other}` has {letter}={size} "
            f"(got shape {tuple(x.shape)})",
            argument=name,
            expected=f"{letter}={size}",
            got=tuple(x.shape),
        )


def check_same_shape(x: torch.Tensor, name: str, ref: torch.Tensor, ref_name: str, letters: Sequence[str]) -> None:
    """Raise :class:`ShapeError` unless ``x`` has the shape of ``ref`` (an argument it must agree with).

    Example:
        >>> check_same_shape(torch.ones(1, 8, 10), "uncertainty", torch.ones(1, 4, 5), "depth", "Bhw")
        Traceback (most recent call last):
        ...
        mvsblocks.validation.ShapeError: `uncertainty` must have the shape of `depth`, (B, h, w)=(1, 4, 5), ...
    """
    check_tensor(x, name)
    if tuple(x.shape) != tuple(ref.shape):
        raise ShapeError(
            f"`{name}` must have the shape of `{ref_name}`, {format_shape(letters)}={tuple(ref.shape)}, "
            f"got {tuple(x.shape)}",
            argument=name,
            expected=tuple(ref.shape),
            got=tuple(x.shape),
        )


def check_like(x: torch.Tensor, name: str, ref: torch.Tensor, ref_name: str) -> None:
    """Raise unless ``x`` has the dtype (:class:`DTypeError`) and the device (:class:`DeviceError`) of ``ref``.

    For arguments that are combined with each other (``K @ E``), so that a mixed call fails here, naming
    both, rather than deep inside a matrix product.

    Example:
        >>> check_like(torch.eye(4), "extrinsics", torch.eye(3).double(), "intrinsics")
        Traceback (most recent call last):
        ...
        mvsblocks.validation.DTypeError: `extrinsics` has dtype torch.float32 but `intrinsics` has torch.float64 ...
    """
    check_tensor(x, name)
    if x.dtype != ref.dtype:
        raise DTypeError(
            f"`{name}` has dtype {x.dtype} but `{ref_name}` has {ref.dtype} (cast one with .to())",
            argument=name,
            expected=ref.dtype,
            got=x.dtype,
        )
    if x.device != ref.device:
        raise DeviceError(
            f"`{name}` is on {x.device} but `{ref_name}` is on {ref.device}: they must share a device",
            argument=name,
            expected=ref.device,
            got=x.device,
        )


def check_floating(x: torch.Tensor, name: str) -> None:
    """Raise :class:`DTypeError` unless ``x`` has a (real) floating-point dtype: not bool, integer or complex."""
    if not x.is_floating_point():
        raise DTypeError(
            f"`{name}` must be a floating-point tensor, got dtype {x.dtype}",
            argument=name,
            expected="floating point",
            got=x.dtype,
        )


def check_real(x: torch.Tensor, name: str, *, allow_bool: bool = False) -> None:
    """Raise :class:`DTypeError` unless ``x`` holds real numbers (integer or floating; bool only if ``allow_bool``)."""
    check_tensor(x, name)
    if x.dtype == torch.bool and allow_bool:
        return
    if x.dtype == torch.bool or x.is_complex():
        kind = "a bool or real number" if allow_bool else "a real number"
        raise DTypeError(
            f"`{name}` must be {kind} tensor (integer or floating point), got dtype {x.dtype}",
            argument=name,
            expected=kind,
            got=x.dtype,
        )


def check_finite(x: torch.Tensor, name: str) -> None:
    """Raise :class:`RangeError` (a ``ValueError``) if ``x`` holds NaN or ±inf. A value check."""
    if checks_enabled() and not bool(torch.isfinite(x).all()):
        raise RangeError(f"`{name}` must be finite, but it contains NaN or inf", argument=name, expected="finite")


def check_positive(x: torch.Tensor, name: str) -> None:
    """Raise :class:`RangeError` unless every entry of ``x`` is finite and > 0. A value check."""
    check_finite(x, name)
    if checks_enabled() and not bool((x > 0).all()):
        minimum = float(x.min())
        raise RangeError(
            f"`{name}` must be strictly positive, got min {minimum:.6g}", argument=name, expected="> 0", got=minimum
        )


def check_increasing(x: torch.Tensor, name: str, dim: int = -1) -> None:
    """Raise :class:`RangeError` unless ``x`` is strictly increasing along ``dim``. A value check."""
    if checks_enabled() and x.shape[dim] > 1 and not bool((x.diff(dim=dim) > 0).all()):
        raise RangeError(
            f"`{name}` must be strictly increasing along dim {dim}", argument=name, expected="strictly increasing"
        )


def singular(matrix: torch.Tensor) -> torch.Tensor:
    """Bool ``(...)``: True where the square matrix ``matrix (..., N, N)`` is singular or not finite.

    Decided in float64 from the inverse's residual ``|inv(M) @ M - I| < 1e-6``, so scaled cameras (focal
    lengths of thousands of pixels, translations of hundreds of millimetres) are not rejected.
    """
    matrix64 = matrix.detach().double()
    inverse, info = torch.linalg.inv_ex(matrix64)
    eye = torch.eye(matrix.shape[-1], dtype=torch.float64, device=matrix.device)
    residual = (inverse @ matrix64 - eye).abs().amax(dim=(-2, -1))
    return (info != 0) | ~torch.isfinite(inverse).all(dim=(-2, -1)) | ~(residual < 1e-6)


def check_invertible(matrix: torch.Tensor, name: str) -> torch.Tensor:
    """Return the inverse of the square matrices ``matrix (..., N, N)``; raise :class:`RangeError` if one is singular.

    With the value checks off, the inverse is returned unchecked.
    """
    if not checks_enabled():
        return torch.linalg.inv(matrix)
    bad = singular(matrix)
    if bool(bad.any()):
        index = tuple(int(i) for i in bad.nonzero()[0])
        raise RangeError(
            f"`{name}` must be invertible, but the matrix at index {index} is singular",
            argument=name,
            expected="invertible",
            got=index,
        )
    return torch.linalg.inv(matrix.double()).to(matrix.dtype)


class Rule(NamedTuple):
    """One value rule for :func:`check_rules`.

    Attributes:
        bad: bool tensor, True where the rule fails (e.g. ``(B, V)`` for one flag per camera).
        message: the error, naming the argument and what it must be.
        argument: the argument's name, for :attr:`RangeError.argument`.
    """

    bad: torch.Tensor
    message: str
    argument: Optional[str] = None


def check_rules(rules: Sequence[Rule]) -> None:
    """Check many value rules with a single device synchronisation; raise :class:`RangeError` for the first failure.

    The message ends with the index of the first offending entry (in the layout of ``rule.bad``).
    A value check: skipped when the checks are off.

    Example:
        >>> K = torch.eye(3).repeat(1, 2, 1, 1); K[0, 1, 0, 0] = -1.0
        >>> check_rules([Rule(~(K[..., 0, 0] > 0), "`K` must have fx > 0", "K")])
        Traceback (most recent call last):
        ...
        mvsblocks.validation.RangeError: `K` must have fx > 0 (first at index (0, 1))
    """
    if not rules or not checks_enabled():
        return
    device = rules[0].bad.device
    failed = torch.stack([rule.bad.any().to(device) for rule in rules]).tolist()
    for rule, fails in zip(rules, failed):
        if fails:
            where = rule.bad.nonzero()
            index = tuple(int(i) for i in where[0]) if where.numel() else ()
            raise RangeError(f"{rule.message} (first at index {index})", argument=rule.argument, got=index)


def check_nonempty(x: torch.Tensor, name: str, letters: Sequence[str]) -> None:
    """Raise :class:`ShapeError` if a dimension of ``x`` is 0, naming it by its shape letter (``B=0``)."""
    for letter, size in zip(letters, x.shape):
        if size == 0:
            raise ShapeError(
                f"`{name}` is empty: {letter}=0 in shape {format_shape(letters)}={tuple(x.shape)}",
                argument=name,
                expected=f"{letter} > 0",
                got=tuple(x.shape),
            )


def check_choice(value: Any, name: str, choices: Iterable[Any]) -> None:
    """Raise :class:`ChoiceError` (a ``ValueError``) unless ``value`` is one of ``choices``."""
    choices = tuple(choices)
    if value not in choices:
        raise ChoiceError(
            f"`{name}` must be one of {choices}, got {value!r}", argument=name, expected=choices, got=value
        )


def check_positive_int(value: Any, name: str, minimum: int = 1) -> None:
    """Raise :class:`RangeError` (a ``ValueError``) unless ``value`` is an ``int`` >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise RangeError(
            f"`{name}` must be an integer >= {minimum}, got {value!r}",
            argument=name,
            expected=f"integer >= {minimum}",
            got=value,
        )
