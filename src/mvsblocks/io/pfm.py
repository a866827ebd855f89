"""Portable Float Map (PFM) depth/image files.

Format: a text header of three whitespace-separated fields (``PF`` colour or ``Pf`` grey; ``width
height``; a scale whose sign gives the byte order, negative = little endian), one whitespace byte,
then ``height`` rows of 32-bit floats stored **bottom-up** (the first stored row is the bottom image
row). :func:`read_pfm` returns rows top-down, :func:`write_pfm` stores them bottom-up.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import List, Tuple

import numpy as np

from mvsblocks.io._common import PathLike, existing_file, to_numpy
from mvsblocks.io.atomic import atomic_file
from mvsblocks.io.errors import DataFormatError

__all__ = ["MAX_PFM_SIDE", "read_pfm", "write_pfm"]

logger = logging.getLogger(__name__)

#: The largest width or height a PFM header may declare; the pixel data must also be in the file,
#: so nothing is allocated for a header that promises more than the file holds.
MAX_PFM_SIDE = 1 << 20

_WHITESPACE = b" \t\r\n\v\f"


def _header_tokens(buf: bytes, path: Path) -> Tuple[List[Tuple[bytes, int]], int]:
    """The four header tokens with their 1-based line numbers, and the index just past the last one.

    Whitespace (any amount, any newlines) separates tokens; a ``#`` starts a comment to the end of
    the line (not standard, but some tools write one).
    """
    tokens: List[Tuple[bytes, int]] = []
    pos = 0
    while len(tokens) < 4:
        while pos < len(buf) and (buf[pos] in _WHITESPACE or buf[pos] == ord("#")):
            if buf[pos] == ord("#"):
                end = buf.find(b"\n", pos)
                pos = len(buf) if end < 0 else end
            else:
                pos += 1
        if pos >= len(buf):
            raise DataFormatError(path, "truncated PFM header, expected 'PF|Pf width height scale'")
        start = pos
        while pos < len(buf) and buf[pos] not in _WHITESPACE:
            pos += 1
        tokens.append((buf[start:pos], buf.count(b"\n", 0, start) + 1))
        if len(tokens) == 1 and tokens[0][0] not in (b"PF", b"Pf"):
            message = f"expected PFM magic 'PF' (colour) or 'Pf' (grey), got {tokens[0][0][:16]!r}"
            raise DataFormatError(path, message, line=tokens[0][1])
    return tokens, pos


def _parse_number(token: bytes, line: int, path: Path, what: str, kind: type) -> float:
    if len(token) > 64 or b"_" in token:  # no number of a sane header is this long (and int() of it would be slow)
        raise DataFormatError(path, f"expected {what}, got {token[:16]!r}...", line=line)
    try:
        return kind(token.decode("ascii"))
    except (UnicodeDecodeError, ValueError):
        raise DataFormatError(path, f"expected {what}, got {token[:16]!r}", line=line) from None


def read_pfm(path: PathLike) -> np.ndarray:
    """Read a PFM file.

    Args:
        path: the ``.pfm`` file.

    Returns:
        ``(H, W)`` float32 for a grey ``Pf`` file or ``(H, W, 3)`` float32 for a colour ``PF`` file,
        row 0 at the top, in native byte order.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        DataFormatError: (a ``ValueError``) a malformed header (with the line number): wrong magic,
            a size that is not a positive integer up to :data:`MAX_PFM_SIDE`, a zero or non-finite
            scale; or less pixel data than the header declares (checked before anything is allocated).

    Example:
        >>> import tempfile, os
        >>> f = os.path.join(tempfile.mkdtemp(), "d.pfm")
        >>> write_pfm(f, np.arange(6, dtype=np.float32).reshape(2, 3))
        >>> read_pfm(f)[1].tolist()
        [3.0, 4.0, 5.0]
    """
    path = existing_file(path)
    buf = path.read_bytes()
    tokens, pos = _header_tokens(buf, path)
    (magic, _), (w_tok, w_line), (h_tok, h_line), (s_tok, s_line) = tokens
    width = int(_parse_number(w_tok, w_line, path, "an integer width", int))
    height = int(_parse_number(h_tok, h_line, path, "an integer height", int))
    scale = float(_parse_number(s_tok, s_line, path, "a float scale (negative = little endian)", float))
    if not (0 < width <= MAX_PFM_SIDE and 0 < height <= MAX_PFM_SIDE):
        message = f"width and height must be in [1, {MAX_PFM_SIDE}], got {width}x{height}"
        raise DataFormatError(path, message, line=w_line)
    if scale == 0.0 or not np.isfinite(scale):
        raise DataFormatError(path, f"scale must be a non-zero finite number, got {scale}", line=s_line)
    channels = 3 if magic == b"PF" else 1
    expected = width * height * channels * 4
    offset = _data_offset(buf, pos, expected, path)
    dtype = np.dtype("<f4" if scale < 0 else ">f4")
    data = np.frombuffer(buf, dtype=dtype, count=width * height * channels, offset=offset)
    image = data.reshape(height, width, channels)[::-1].astype(np.float32)
    return image[..., 0] if channels == 1 else image


def _data_offset(buf: bytes, pos: int, expected: int, path: Path) -> int:
    """Where the pixel data starts: after the single whitespace byte that ends the header (``\\r\\n`` ok)."""
    candidates = [pos + 1]
    if buf[pos : pos + 2] == b"\r\n":
        candidates.insert(0, pos + 2)
    for offset in candidates:
        if len(buf) - offset == expected:
            return offset
    offset = candidates[0]
    available = len(buf) - offset
    if available < expected:
        raise DataFormatError(path, f"expected {expected} bytes of pixel data after the header, found {available}")
    logger.warning("%s: %d trailing bytes after the PFM pixel data ignored", path, available - expected)
    return offset


def write_pfm(path: PathLike, array, *, little_endian: bool = True, overwrite: bool = False) -> None:
    """Write a PFM file (rows stored bottom-up, as the format requires).

    Args:
        path: the ``.pfm`` file to create (parent folders are created).
        array: ``(H, W)`` or ``(H, W, 1)`` (grey ``Pf``) or ``(H, W, 3)`` (colour ``PF``), any real dtype;
            numpy or torch. Stored as float32.
        little_endian: byte order (written as scale ``-1`` for little, ``1`` for big endian).
        overwrite: replace an existing file.

    Raises:
        ValueError: ``array`` has another shape.
        FileExistsError: ``path`` exists and ``overwrite`` is False.

    Example:
        >>> import tempfile, os
        >>> f = os.path.join(tempfile.mkdtemp(), "c.pfm")
        >>> write_pfm(f, np.zeros((4, 5, 3)), little_endian=False)
        >>> read_pfm(f).shape
        (4, 5, 3)
    """
    data = to_numpy(array)
    if data.ndim == 3 and data.shape[2] == 1:
        data = data[..., 0]
    if not (data.ndim == 2 or (data.ndim == 3 and data.shape[2] == 3)) or 0 in data.shape:
        raise ValueError(f"`array` must have shape (H, W), (H, W, 1) or (H, W, 3), got {data.shape}")
    if not np.issubdtype(data.dtype, np.number) or np.iscomplexobj(data):
        raise ValueError(f"`array` must hold real numbers, got dtype {data.dtype}")
    height, width = data.shape[:2]
    magic = "PF" if data.ndim == 3 else "Pf"
    header = f"{magic}\n{width} {height}\n{-1.0 if little_endian else 1.0}\n".encode("ascii")
    body = np.ascontiguousarray(data[::-1], dtype="<f4" if little_endian else ">f4").tobytes()
    with atomic_file(path, overwrite) as temporary:
        temporary.write_bytes(header + body)
