"""Paths are never trusted: every name read from a file or passed as a scan name stays inside its root.

The readers, the :class:`~mvsblocks.data.MVSDataset` and the writers build every path below a root
(the dataset root, a scan folder, a COLMAP image folder, an output root) through :func:`confined_path`.
It refuses, before anything is read or written:

- an empty part, a NUL character, an absolute path (POSIX ``/x`` or Windows ``C:\\x``, ``\\\\server``);
- a ``..`` component (``/`` and ``\\`` both count as separators);
- a path that leaves the root through a symbolic link (it is resolved and must stay below the
  resolved root).

Scan names are single folder names (:func:`check_name`): no separators at all, and no leading ``.``
(hidden names are reserved for the writers' temporary folders).

A bad name taken from a file raises :class:`~mvsblocks.io.errors.DataFormatError` naming the
file and line (pass ``source=(file, line)``); a bad argument raises :class:`ValueError`.
"""

from __future__ import annotations

import re
from pathlib import Path, PureWindowsPath
from typing import Optional, Tuple

from mvsblocks.io._common import PathLike
from mvsblocks.io.errors import DataFormatError

__all__ = ["Source", "check_name", "check_relative", "confined_path"]

#: Where a name was read: ``(file, 1-based line)``; ``None`` for a function argument.
Source = Optional[Tuple[PathLike, Optional[int]]]

_SEPARATORS = re.compile(r"[/\\]")


def _fail(message: str, source: Source) -> None:
    if source is None:
        raise ValueError(message)
    raise DataFormatError(source[0], message, line=source[1])


def check_relative(relative: str, what: str, *, source: Source = None) -> str:
    """Check that ``relative`` is a relative path that cannot climb out of the folder it is joined to.

    Args:
        relative: a relative path (``/`` or ``\\`` separated), e.g. a COLMAP image name ``"cam0/a.jpg"``.
        what: names the value in the error message.
        source: ``(file, line)`` the value was read from, if any.

    Returns:
        ``relative`` unchanged.

    Raises:
        ValueError: (:class:`DataFormatError` when ``source`` is given) an empty or non-string value,
            a NUL character, an absolute path or a ``..`` component.

    Example:
        >>> check_relative("cam0/a.jpg", "image name")
        'cam0/a.jpg'
        >>> check_relative("../a.jpg", "image name")
        Traceback (most recent call last):
        ...
        ValueError: image name '../a.jpg' must stay inside its folder: it has a '..' component
    """
    if not isinstance(relative, str) or not relative:
        _fail(f"{what} must be a non-empty string, got {relative!r}", source)
    if "\x00" in relative:
        _fail(f"{what} {relative!r} contains a NUL character", source)
    windows = PureWindowsPath(relative)
    if relative.startswith(("/", "\\")) or windows.drive or windows.is_absolute():
        _fail(f"{what} {relative!r} must be a relative path, not an absolute one", source)
    if ".." in _SEPARATORS.split(relative):
        _fail(f"{what} {relative!r} must stay inside its folder: it has a '..' component", source)
    return relative


def check_name(name: str, what: str = "scan name", *, source: Source = None) -> str:
    """Check that ``name`` is one plain folder or file name (no separators, no leading ``.``).

    Raises:
        ValueError: (:class:`DataFormatError` when ``source`` is given) naming ``what``.

    Example:
        >>> check_name("scan1")
        'scan1'
        >>> check_name("a/b")
        Traceback (most recent call last):
        ...
        ValueError: scan name 'a/b' must be a single folder name (no '/' or '\\\\')
    """
    check_relative(name, what, source=source)
    if _SEPARATORS.search(name):
        _fail(f"{what} {name!r} must be a single folder name (no '/' or '\\\\')", source)
    if name.startswith(".") or name != name.strip():
        _fail(f"{what} {name!r} must not start with '.' or have surrounding spaces", source)
    return name


def confined_path(root: PathLike, *parts: str, what: str = "path", source: Source = None) -> Path:
    """``root / part / ...`` after checking that it stays inside ``root``, symbolic links resolved.

    Args:
        root: the folder the path must stay in (need not exist yet).
        *parts: relative parts (each checked by :func:`check_relative`).
        what: names the value in the error message.
        source: ``(file, line)`` the parts were read from, if any.

    Returns:
        The joined path, not resolved (so it reads as the caller built it).

    Raises:
        ValueError: (:class:`DataFormatError` when ``source`` is given) a bad part, or a path whose
            resolution (through symbolic links) leaves ``root``.

    Example:
        >>> confined_path("/data", "scan1", "cams/00000000_cam.txt").as_posix()
        '/data/scan1/cams/00000000_cam.txt'
    """
    root = Path(root)
    for part in parts:
        check_relative(part, what, source=source)
    joined = root.joinpath(*parts)
    real_root = root.resolve()
    real = joined.resolve()
    if real != real_root and not real.is_relative_to(real_root):
        _fail(f"{what} {joined} resolves to {real}, outside {real_root} (a symbolic link escapes the root)", source)
    return joined
