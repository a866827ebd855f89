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
from typing import Iterator, List, NamedTuple, Optional, Tuple

import numpy as np

from mvsblocks.data.io._common import PathLike, format_float, output_file, text_lines, to_numpy

__all__ = ["CamFile", "read_cam", "write_cam"]

logger = logging.getLogger(__name__)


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
    try:
        values = [float(tok) for tok in text.split()]
    except ValueError:
        values = []
    if len(values) not in count:
        want = " or ".join(str(c) for c in count)
        raise ValueError(f"{path}: line {number}: expected {want} numbers for the {what}, got {text!r}")
    return values


def _next(lines: Iterator[Tuple[int, str]], what: str, path: PathLike) -> Tuple[int, str]:
    try:
        return next(lines)
    except StopIteration:
        raise ValueError(f"{path}: file ended early, expected the {what}") from None


def _keyword(lines: Iterator[Tuple[int, str]], word: str, path: PathLike) -> None:
    number, text = _next(lines, f"'{word}' header", path)
    if text.lower() != word:
        raise ValueError(f"{path}: line {number}: expected the '{word}' header, got {text!r}")


def read_cam(path: PathLike) -> CamFile:
    """Read an MVSNet ``cam.txt``.

    Args:
        path: the camera file.

    Returns:
        A :class:`CamFile`; ``depth_num`` / ``depth_max`` are ``None`` when the depth line omits them.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: a missing header, a row with the wrong number of values, or a missing depth line,
            with the file path and the line number.

    Example:
        >>> import tempfile, os
        >>> f = os.path.join(tempfile.mkdtemp(), "00000000_cam.txt")
        >>> write_cam(f, CamFile(np.eye(4), np.diag([100.0, 100.0, 1.0]), 425.0, 2.5, 192))
        >>> cam = read_cam(f)
        >>> cam.depth_num, cam.depth_max
        (192, None)
    """
    lines = iter(text_lines(path))
    _keyword(lines, "extrinsic", path)
    extrinsic = [_numbers(_next(lines, "extrinsic row", path), (4,), "extrinsic row", path) for _ in range(4)]
    _keyword(lines, "intrinsic", path)
    intrinsic = [_numbers(_next(lines, "intrinsic row", path), (3,), "intrinsic row", path) for _ in range(3)]
    depth_line = _next(lines, "depth line 'depth_min depth_interval [depth_num [depth_max]]'", path)
    depth = _numbers(depth_line, (2, 3, 4), "depth line 'depth_min depth_interval [depth_num [depth_max]]'", path)
    depth_num = None
    if len(depth) >= 3:
        if depth[2] != int(depth[2]) or depth[2] < 1:
            raise ValueError(f"{path}: line {depth_line[0]}: depth_num must be a positive integer, got {depth[2]}")
        depth_num = int(depth[2])
    extra = sum(1 for _ in lines)
    if extra:
        logger.debug("%s: %d lines after the depth line ignored", path, extra)
    return CamFile(
        extrinsic=np.asarray(extrinsic, dtype=np.float64),
        intrinsic=np.asarray(intrinsic, dtype=np.float64),
        depth_min=depth[0],
        depth_interval=depth[1],
        depth_num=depth_num,
        depth_max=depth[3] if len(depth) == 4 else None,
    )


def write_cam(path: PathLike, cam: CamFile, overwrite: bool = False) -> None:
    """Write an MVSNet ``cam.txt`` (numbers in shortest round-trip form).

    Args:
        path: the file to create (parent folders are created).
        cam: a :class:`CamFile`; ``depth_max`` needs ``depth_num`` (the depth line is positional).
        overwrite: replace an existing file.

    Raises:
        ValueError: wrong matrix shapes, or ``depth_max`` without ``depth_num``.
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
    output_file(path, overwrite).write_text("\n".join(rows) + "\n", encoding="utf-8")
