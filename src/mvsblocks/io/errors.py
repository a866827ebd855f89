"""The strict text and number parsing every reader shares, and their one error type.

Every reader in :mod:`mvsblocks.io` (PFM, ``cam.txt``, ``pair.txt``, images, the COLMAP TEXT
model, scan list files) raises :class:`~mvsblocks.validation.DataFormatError` for a malformed file: truncated or corrupt
data, text that is not UTF-8, numbers that overflow or are not finite, values out of their range,
duplicate ids, inconsistent counts. It is a :class:`ValueError`, so ``except ValueError`` keeps
working. A missing file is a :class:`FileNotFoundError`, as before.

Numbers are parsed strictly: integers are ASCII digits with an optional sign (``"1.0"`` is not an
integer id), floats are decimal (no ``nan``, ``inf``, ``1_000`` or non-ASCII digits).
"""

from __future__ import annotations

import math
import re
from typing import List, Optional, Tuple

from mvsblocks.io._common import PathLike, existing_file
from mvsblocks.validation.core import DataFormatError

__all__ = ["MAX_INT", "DataFormatError", "parse_float", "parse_int", "read_text_lines"]

#: The largest magnitude an integer field may have (int64); larger values are malformed.
MAX_INT = 2**63 - 1

_INT = re.compile(r"[+-]?[0-9]{1,19}")
_NON_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_FLOAT = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")


def read_text_lines(path: PathLike, keep_blank: bool = False) -> List[Tuple[int, str]]:
    """The stripped lines of a UTF-8 text file as ``(line_number, text)``, 1-based; blank ones dropped
    unless ``keep_blank``.

    A leading byte-order mark is dropped; lines end at ``\\n`` (a trailing ``\\r`` is stripped).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        DataFormatError: bytes that are not UTF-8, or a NUL character (naming the line).

    Example:
        >>> import tempfile, os
        >>> f = os.path.join(tempfile.mkdtemp(), "list.txt")
        >>> _ = open(f, "w").write("scan1\\n\\n  scan2 \\n")
        >>> read_text_lines(f)
        [(1, 'scan1'), (3, 'scan2')]
    """
    path = existing_file(path)
    data = path.read_bytes()
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        raise DataFormatError(path, f"not UTF-8 text (byte {data[error.start]:#04x})", line=line) from None
    lines = []
    for index, raw in enumerate(text.split("\n")):
        if "\x00" in raw:
            raise DataFormatError(path, "NUL character in a text file", line=index + 1)
        if raw.strip() or keep_blank:
            lines.append((index + 1, raw.strip()))
    return lines


def parse_int(
    token: str,
    path: PathLike,
    line: Optional[int],
    what: str,
    *,
    low: Optional[int] = None,
    high: Optional[int] = None,
) -> int:
    """``token`` as an integer in ``[low, high)`` (``None``: unbounded up to :data:`MAX_INT`).

    Raises:
        DataFormatError: not an integer, an overflow, or out of range; naming ``what``.

    Example:
        >>> parse_int("12", "pair.txt", 1, "view id", low=0, high=49)
        12
    """
    if not _INT.fullmatch(token) or abs(int(token)) > MAX_INT:
        raise DataFormatError(path, f"expected an integer {what}, got {token[:32]!r}", line=line)
    value = int(token)
    if high is not None and not (low if low is not None else -MAX_INT) <= value < high:
        raise DataFormatError(path, f"{what} {value} is out of range [{low}, {high})", line=line)
    if low is not None and value < low:
        raise DataFormatError(path, f"{what} {value} must be >= {low}", line=line)
    return value


def parse_float(token: str, path: PathLike, line: Optional[int], what: str, *, positive: bool = False) -> float:
    """``token`` as a finite float (and ``> 0`` if ``positive``).

    Raises:
        DataFormatError: not a decimal number, not finite (``nan``, ``inf``, an overflow such as
            ``1e999``), or not positive when required; naming ``what``.

    Example:
        >>> parse_float("2.5e2", "cam.txt", 12, "depth_min", positive=True)
        250.0
    """
    if _NON_FINITE.fullmatch(token):
        raise DataFormatError(path, f"{what} must be finite, got {token[:32]!r}", line=line)
    if not _FLOAT.fullmatch(token):
        raise DataFormatError(path, f"expected a float {what}, got {token[:32]!r}", line=line)
    value = float(token)
    if not math.isfinite(value):
        raise DataFormatError(path, f"{what} must be finite, got {token[:32]!r}", line=line)
    if positive and not value > 0:
        raise DataFormatError(path, f"{what} must be > 0, got {value!r}", line=line)
    return value
