"""MVSNet/CasMVSNet ``cam.txt`` camera files.

Format (blank lines and extra spaces are tolerated; lines after the depth line are ignored)::

    extrinsic
    r11 r12 r13 t1
    r21 r22 r23 t2
    r31 r32 r33 t3
    0 0 0 1

    intrinsic
    fx 0 cx
    0 fy cy
    0 0 1

    depth_min depth_interval [depth_num [depth_max]]

Convention:
    The extrinsic is world→camera ``(4, 4)`` with OpenCV axes; ``K`` is ``(3, 3)`` at the resolution
    the file describes (the DTU *training* cams describe 1/4-resolution 160x128 images); depths are
    camera z in scene units (mm on DTU).
"""

from __future__ import annotations

import logging
import re
from typing import Iterator, List, NamedTuple, Optional, Tuple

import numpy as np

from mvsblocks.io._common import PathLike, format_float, to_numpy
from mvsblocks.io.atomic import atomic_file
from mvsblocks.io.errors import DataFormatError, parse_float, read_text_lines

__all__ = ["MAX_DEPTH_NUM", "CamFile", "read_cam", "write_cam"]

logger = logging.getLogger(__name__)

#: The largest ``depth_num`` a cam file may give (a larger one is malformed, not a sweep).
MAX_DEPTH_NUM = 100_000
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|[+-]?(?:nan|inf|infinity)", re.IGNORECASE)


class CamFile(NamedTuple):
    """The contents of one ``cam.txt``.

    Attributes:
        extrinsic: world→camera ``(4, 4)`` float64.
        intrinsic: ``K (3, 3)`` float64.
        depth_min: the first depth hypothesis.
        depth_interval: the spacing of the hypotheses (before any ``interval_scale``).
        depth_num: number of hypotheses, if the file gives it.
        depth_max: the last depth, if the file gives it.
    """

    extrinsic: np.ndarray
    intrinsic: np.ndarray
    depth_min: float
    depth_interval: float
    depth_num: Optional[int] = None
    depth_max: Optional[float] = None


def _numbers(line: Tuple[int, str], count: Tuple[int, ...], what: str, path: PathLike) -> List[float]:
    number, text = line
    tokens = text.split()
    want = " or ".join(str(c) for c in count)
    if len(tokens) not in count or not all(_NUMBER.fullmatch(tok) for tok in tokens):
        raise DataFormatError(path, f"expected {want} numbers for the {what}, got {text[:80]!r}", line=number)
    return [parse_float(tok, path, number, f"the {what}") for tok in tokens]


def _next(lines: Iterator[Tuple[int, str]], what: str, path: PathLike) -> Tuple[int, str]:
    try:
        return next(lines)
    except StopIteration:
        raise DataFormatError(path, f"file ended early, expected the {what}") from None


def _keyword(lines: Iterator[Tuple[int, str]], word: str, path: PathLike) -> None:
    number, text = _next(lines, f"'{word}' header", path)
    if text.lower() != word:
        raise DataFormatError(path, f"expected the '{word}' header, got {text[:80]!r}", line=number)


def _matrix(lines: Iterator[Tuple[int, str]], word: str, size: int, path: PathLike) -> Tuple[np.ndarray, List[int]]:
    """The ``size x size`` matrix under the ``word`` header, and the line number of each row."""
    _keyword(lines, word, path)
    rows = [_next(lines, f"{word} row", path) for _ in range(size)]
    matrix = np.asarray([_numbers(row, (size,), f"{word} row", path) for row in rows], dtype=np.float64)
    return matrix, [number for number, _ in rows]


def _check_matrices(extrinsic: np.ndarray, intrinsic: np.ndarray, lines: Tuple[List[int], List[int]], path) -> None:
    if not np.array_equal(extrinsic[3], [0.0, 0.0, 0.0, 1.0]):
        message = f"the extrinsic's last row must be '0 0 0 1', got {extrinsic[3].tolist()}"
        raise DataFormatError(path, message, line=lines[0][3])
    bad_rows = [row for row, ok in enumerate([intrinsic[0, 0] > 0, intrinsic[1, 1] > 0 and intrinsic[1, 0] == 0,
                np.array_equal(intrinsic[2], [0.0, 0.0, 1.0])]) if not ok]  # fmt: skip
    if bad_rows:
        message = f"the intrinsic must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]], fx, fy > 0; got {intrinsic.tolist()}"
        raise DataFormatError(path, message, line=lines[1][bad_rows[0]])


def _depth_fields(line: Tuple[int, str], path: PathLike) -> Tuple[float, float, Optional[int], Optional[float]]:
    what = "depth line 'depth_min depth_interval [depth_num [depth_max]]'"
    depth = _numbers(line, (2, 3, 4), what, path)
    number = line[0]
    if not (depth[0] > 0 and depth[1] > 0):
        message = f"depth_min and depth_interval must be > 0, got {depth[0]!r} {depth[1]!r}"
        raise DataFormatError(path, message, line=number)
    depth_num = None
    if len(depth) >= 3:
        if depth[2] != int(depth[2]) or not 1 <= depth[2] <= MAX_DEPTH_NUM:
            raise DataFormatError(
                path, f"depth_num must be a positive integer (at most {MAX_DEPTH_NUM}), got {depth[2]}", line=number
            )
        depth_num = int(depth[2])
    depth_max = depth[3] if len(depth) == 4 else None
    if depth_max is not None and not depth_max > depth[0]:
        raise DataFormatError(path, f"depth_max {depth_max!r} must be > depth_min {depth[0]!r}", line=number)
    return depth[0], depth[1], depth_num, depth_max


def read_cam(path: PathLike) -> CamFile:
    """Read an MVSNet ``cam.txt``.

    Args:
        path: the camera file.

    Returns:
        A :class:`CamFile`; ``depth_num`` / ``depth_max`` are ``None`` when the depth line omits them.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        DataFormatError: (a ``ValueError``) a missing header, a row with the wrong number of values, a
            number that is not finite, an extrinsic whose last row is not ``0 0 0 1``, an intrinsic
            that is not upper-triangular with positive focal lengths, a non-positive depth or interval,
            a ``depth_num`` that is not a positive integer, ``depth_max <= depth_min``, a missing depth
            line or text that is not UTF-8, with the file path and the line number.

    Example:
        >>> import tempfile, os
        >>> f = os.path.join(tempfile.mkdtemp(), "00000000_cam.txt")
        >>> write_cam(f, CamFile(np.eye(4), np.diag([100.0, 100.0, 1.0]), 425.0, 2.5, 192))
        >>> cam = read_cam(f)
        >>> cam.depth_num, cam.depth_max
        (192, None)
    """
    lines = iter(read_text_lines(path))
    extrinsic, extrinsic_lines = _matrix(lines, "extrinsic", 4, path)
    intrinsic, intrinsic_lines = _matrix(lines, "intrinsic", 3, path)
    _check_matrices(extrinsic, intrinsic, (extrinsic_lines, intrinsic_lines), path)
    depth_line = _next(lines, "depth line 'depth_min depth_interval [depth_num [depth_max]]'", path)
    depth_min, depth_interval, depth_num, depth_max = _depth_fields(depth_line, path)
    extra = sum(1 for _ in lines)
    if extra:
        logger.debug("%s: %d lines after the depth line ignored", path, extra)
    return CamFile(extrinsic, intrinsic, depth_min, depth_interval, depth_num, depth_max)


def write_cam(path: PathLike, cam: CamFile, overwrite: bool = False) -> None:
    """Write an MVSNet ``cam.txt`` (numbers in shortest round-trip form).

    Args:
        path: the file to create (parent folders are created).
        cam: a :class:`CamFile`; ``depth_max`` needs ``depth_num`` (the depth line is positional).
        overwrite: replace an existing file.

    Raises:
        ValueError: wrong matrix shapes, values that are not finite, a non-positive depth or interval,
            or ``depth_max`` without ``depth_num``.
        FileExistsError: ``path`` exists and ``overwrite`` is False.

    Example:
        >>> import tempfile, os
        >>> f = os.path.join(tempfile.mkdtemp(), "cam.txt")
        >>> write_cam(f, CamFile(np.eye(4), np.eye(3), 1.0, 0.5))
        >>> read_cam(f).depth_interval
        0.5
    """
    extrinsic = to_numpy(cam.extrinsic).astype(np.float64)
    intrinsic = to_numpy(cam.intrinsic).astype(np.float64)
    if extrinsic.shape != (4, 4):
        raise ValueError(f"`cam.extrinsic` must have shape (4, 4), got {extrinsic.shape}")
    if intrinsic.shape != (3, 3):
        raise ValueError(f"`cam.intrinsic` must have shape (3, 3), got {intrinsic.shape}")
    if not (np.isfinite(extrinsic).all() and np.isfinite(intrinsic).all()):
        raise ValueError("`cam.extrinsic` and `cam.intrinsic` must be finite")
    if not (np.isfinite([cam.depth_min, cam.depth_interval]).all() and cam.depth_min > 0 and cam.depth_interval > 0):
        raise ValueError(f"`cam.depth_min` and `cam.depth_interval` must be finite and > 0, got {cam[2:4]!r}")
    if cam.depth_max is not None and cam.depth_num is None:
        raise ValueError("`cam.depth_max` needs `cam.depth_num`: the depth line is 'min interval [num [max]]'")
    if cam.depth_num is not None and (int(cam.depth_num) != cam.depth_num or cam.depth_num < 1):
        raise ValueError(f"`cam.depth_num` must be a positive integer, got {cam.depth_num!r}")
    depth = [format_float(cam.depth_min), format_float(cam.depth_interval)]
    if cam.depth_num is not None:
        depth.append(str(int(cam.depth_num)))
    if cam.depth_max is not None:
        depth.append(format_float(cam.depth_max))
    rows = ["extrinsic", *(" ".join(format_float(v) for v in row) for row in extrinsic), ""]
    rows += ["intrinsic", *(" ".join(format_float(v) for v in row) for row in intrinsic), ""]
    rows.append(" ".join(depth))
    with atomic_file(path, overwrite) as temporary:
        temporary.write_text("\n".join(rows) + "\n", encoding="utf-8")
