"""The one place that raises input errors.

Every public function validates its arguments through these helpers, so that a bad call fails with a
message that names the argument, the expected shape (in the library's shape letters B, V, C, D, H, W)
and what was received. Shape patterns are matched by :func:`kornia.core.check.KORNIA_CHECK_SHAPE`;
the helpers add the argument name and raise :class:`ValueError` / :class:`TypeError`.

Value checks (finite, positive, increasing, invertible) read tensor values and therefore synchronise
with the device. Public functions run them; internal hot loops call the private ``_unchecked``
variants. Under ``torch.compile`` the value checks are skipped (they would break the graph); shape and
dtype checks always run.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any, NamedTuple

import torch
from kornia.core.check import KORNIA_CHECK_SHAPE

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
    "format_shape",
    "singular",
]


def format_shape(pattern: Sequence[str]) -> str:
    """Format a shape pattern such as ``["B", "C", "H", "W"]`` as ``(B, C, H, W)``."""
    return "(" + ", ".join(pattern) + ")"


def check_tensor(x: Any, name: str) -> None:
    """Raise ``TypeError`` unless ``x`` is a :class:`torch.Tensor`."""
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"`{name}` must be a torch.Tensor, got {type(x).__name__}")


def check_shape(x: Any, name: str, *patterns: Sequence[str]) -> None:
    """Raise ``ValueError`` unless ``x`` matches one of the shape ``patterns``.

    A pattern entry made of digits must equal that dimension; any other entry (``"B"``) matches any
    size. Example: ``check_shape(t, "depth_hypotheses", ["B", "D"], ["B", "D", "H", "W"])``.
    """
    check_tensor(x, name)
    for pattern in patterns:
        if KORNIA_CHECK_SHAPE(x, list(pattern), raises=False):
            return
    expected = " or ".join(format_shape(p) for p in patterns)
    raise ValueError(f"`{name}` must have shape {expected}, got {tuple(x.shape)}")


def check_dim_size(x: torch.Tensor, name: str, dim: int, size: int, letter: str, other: str) -> None:
    """Raise ``ValueError`` unless ``x.shape[dim] == size`` (a size shared with argument ``other``)."""
    if x.shape[dim] != size:
        raise ValueError(
            f"`{name}` has {letter}={x.shape[dim]} at dim {dim} but `{other}` has {letter}={size} "
            f"(got shape {tuple(x.shape)})"
        )


def check_same_shape(x: torch.Tensor, name: str, ref: torch.Tensor, ref_name: str, letters: Sequence[str]) -> None:
    """Raise ``ValueError`` unless ``x`` has the shape of ``ref`` (an argument it must agree with).

    Example:
        >>> check_same_shape(torch.ones(1, 8, 10), "uncertainty", torch.ones(1, 4, 5), "depth", "Bhw")
        Traceback (most recent call last):
        ...
        ValueError: `uncertainty` must have the shape of `depth`, (B, h, w)=(1, 4, 5), got (1, 8, 10)
    """
    check_tensor(x, name)
    if tuple(x.shape) != tuple(ref.shape):
        raise ValueError(
            f"`{name}` must have the shape of `{ref_name}`, {format_shape(letters)}={tuple(ref.shape)}, "
            f"got {tuple(x.shape)}"
        )


def check_like(x: torch.Tensor, name: str, ref: torch.Tensor, ref_name: str) -> None:
    """Raise unless ``x`` has the dtype (``TypeError``) and the device (``ValueError``) of ``ref``.

    For arguments that are combined with each other (``K @ E``), so that a mixed call fails here, naming
    both, rather than deep inside a matrix product.

    Example:
        >>> check_like(torch.eye(4), "extrinsics", torch.eye(3).double(), "intrinsics")
        Traceback (most recent call last):
        ...
        TypeError: `extrinsics` has dtype torch.float32 but `intrinsics` has torch.float64 (cast one with .to())
    """
    check_tensor(x, name)
    if x.dtype != ref.dtype:
        raise TypeError(f"`{name}` has dtype {x.dtype} but `{ref_name}` has {ref.dtype} (cast one with .to())")
    if x.device != ref.device:
        raise ValueError(f"`{name}` is on {x.device} but `{ref_name}` is on {ref.device}: they must share a device")


def check_floating(x: torch.Tensor, name: str) -> None:
    """Raise ``TypeError`` unless ``x`` has a (real) floating-point dtype: not bool, integer or complex."""
    if not x.is_floating_point():
        raise TypeError(f"`{name}` must be a floating-point tensor, got dtype {x.dtype}")


def check_real(x: torch.Tensor, name: str, *, allow_bool: bool = False) -> None:
    """Raise ``TypeError`` unless ``x`` holds real numbers (integer or floating; bool only if ``allow_bool``)."""
    check_tensor(x, name)
    if x.dtype == torch.bool and allow_bool:
        return
    if x.dtype == torch.bool or x.is_complex():
        kind = "a bool or real number" if allow_bool else "a real number"
        raise TypeError(f"`{name}` must be {kind} tensor (integer or floating point), got dtype {x.dtype}")


def _tracing() -> bool:
    return torch.compiler.is_compiling()


def check_finite(x: torch.Tensor, name: str) -> None:
    """Raise ``ValueError`` if ``x`` holds NaN or ±inf."""
    if _tracing():
        return
    if not bool(torch.isfinite(x).all()):
        raise ValueError(f"`{name}` must be finite, but it contains NaN or inf")


def check_positive(x: torch.Tensor, name: str) -> None:
    """Raise ``ValueError`` unless every entry of ``x`` is finite and > 0."""
    check_finite(x, name)
    if _tracing():
        return
    if not bool((x > 0).all()):
        raise ValueError(f"`{name}` must be strictly positive, got min {float(x.min()):.6g}")


def check_increasing(x: torch.Tensor, name: str, dim: int = -1) -> None:
    """Raise ``ValueError`` unless ``x`` is strictly increasing along ``dim``."""
    if _tracing():
        return
    if x.shape[dim] > 1 and not bool((x.diff(dim=dim) > 0).all()):
        raise ValueError(f"`{name}` must be strictly increasing along dim {dim}")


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
    """Return the inverse of the square matrices ``matrix (..., N, N)``; raise if any is singular."""
    if _tracing():
        return torch.linalg.inv(matrix)
    bad = singular(matrix)
    if bool(bad.any()):
        index = tuple(int(i) for i in bad.nonzero()[0])
        raise ValueError(f"`{name}` must be invertible, but the matrix at index {index} is singular")
    return torch.linalg.inv(matrix.double()).to(matrix.dtype)


class Rule(NamedTuple):
    """One value rule for :func:`check_rules`.

    Attributes:
        bad: bool tensor, True where the rule fails (e.g. ``(B, V)`` for one flag per camera).
        message: the error, naming the argument and what it must be.
    """

    bad: torch.Tensor
    message: str


def check_rules(rules: Sequence[Rule]) -> None:
    """Check many value rules with a single device synchronisation; raise ``ValueError`` for the first failure.

    The message ends with the index of the first offending entry (in the layout of ``rule.bad``).
    Skipped under ``torch.compile``.

    Example:
        >>> K = torch.eye(3).repeat(1, 2, 1, 1); K[0, 1, 0, 0] = -1.0
        >>> check_rules([Rule(~(K[..., 0, 0] > 0), "`K` must have fx > 0")])
        Traceback (most recent call last):
        ...
        ValueError: `K` must have fx > 0 (first at index (0, 1))
    """
    if _tracing() or not rules:
        return
    device = rules[0].bad.device
    failed = torch.stack([rule.bad.any().to(device) for rule in rules]).tolist()
    for rule, fails in zip(rules, failed):
        if fails:
            where = rule.bad.nonzero()
            index = tuple(int(i) for i in where[0]) if where.numel() else ()
            raise ValueError(f"{rule.message} (first at index {index})")


def check_nonempty(x: torch.Tensor, name: str, letters: Sequence[str]) -> None:
    """Raise ``ValueError`` if a dimension of ``x`` is 0, naming it by its shape letter (``B=0``)."""
    for letter, size in zip(letters, x.shape):
        if size == 0:
            raise ValueError(f"`{name}` is empty: {letter}=0 in shape {format_shape(letters)}={tuple(x.shape)}")


def check_choice(value: Any, name: str, choices: Iterable[Any]) -> None:
    """Raise ``ValueError`` unless ``value`` is one of ``choices``."""
    choices = tuple(choices)
    if value not in choices:
        raise ValueError(f"`{name}` must be one of {choices}, got {value!r}")


def check_positive_int(value: Any, name: str, minimum: int = 1) -> None:
    """Raise ``ValueError`` unless ``value`` is an ``int`` >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"`{name}` must be an integer >= {minimum}, got {value!r}")
