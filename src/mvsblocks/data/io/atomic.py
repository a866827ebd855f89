"""Writes that never leave a half-written output: build it under a temporary name, then rename it in.

- :func:`atomic_file`: one file is written to a hidden sibling ``.{name}.{token}.partial`` and moved
  over the target with :func:`os.replace` (atomic on POSIX and Windows) once it is complete.
- :func:`staged_dir`: a folder's entries (a scene's ``images/``, ``cams/``, ``pair.txt``, ...) are
  written into a hidden sibling folder ``.{name}.{token}.partial``. When it is complete, a new folder
  is renamed into place; an existing one has the entries being replaced renamed aside into
  ``.{name}.{token}.old``, the new entries renamed in, and the old ones deleted. Entries the writer does
  not own (a user's notes, a reconstruction) are kept.

If anything fails (an exception, a full disk) before the swap, the old output is untouched and the
temporary output is removed; if a rename of the swap fails, the renames done so far are undone.
Symbolic links among the replaced entries are removed, never followed.
"""

from __future__ import annotations

import os
import secrets
import shutil
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from mvsblocks.data.io._common import PathLike

__all__ = ["atomic_file", "staged_dir"]


def _sibling(path: Path, suffix: str) -> Path:
    return path.with_name(f".{path.name}.{secrets.token_hex(6)}.{suffix}")


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    elif os.path.lexists(path):
        path.unlink()


@contextmanager
def atomic_file(path: PathLike, overwrite: bool) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path`` atomically.

    Args:
        path: the file to create (parent folders are created).
        overwrite: replace an existing file.

    Raises:
        IsADirectoryError: ``path`` is a folder.
        FileExistsError: ``path`` exists and ``overwrite`` is False.

    Example:
        >>> import tempfile, os
        >>> target = os.path.join(tempfile.mkdtemp(), "a.txt")
        >>> with atomic_file(target, overwrite=False) as tmp:
        ...     _ = tmp.write_text("done")
        >>> open(target).read(), len(os.listdir(os.path.dirname(target)))
        ('done', 1)
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a directory; expected a file path to write")
    if os.path.lexists(path) and not overwrite:
        raise FileExistsError(f"{path} already exists; pass overwrite=True to replace it")
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = _sibling(path, "partial")
    try:
        yield temporary
        _fsync(temporary)  # the content reaches the disk before the name does
        os.replace(temporary, path)
    finally:
        if os.path.lexists(temporary):
            _remove(temporary)


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _owned(folder: Path, names: Sequence[str]) -> list:
    return [name for name in names if os.path.lexists(folder / name)]


@contextmanager
def staged_dir(folder: PathLike, owned: Sequence[str], overwrite: bool) -> Iterator[Path]:
    """Yield an empty staging folder; on success its entries replace those of ``folder``.

    Args:
        folder: the output folder (created if missing; its parent is created too).
        owned: the entry names the writer owns inside ``folder``; existing ones are replaced (with
            ``overwrite``), all others are kept. Whatever the staging folder holds is owned as well.
        overwrite: replace existing owned entries; without it they raise ``FileExistsError`` before
            anything is written.

    Raises:
        FileExistsError: owned entries exist and ``overwrite`` is False.
        NotADirectoryError: ``folder`` exists and is not a folder, or is a symbolic link.

    Example:
        >>> import tempfile, os
        >>> scene = os.path.join(tempfile.mkdtemp(), "scan1")
        >>> with staged_dir(scene, ["pair.txt"], overwrite=False) as stage:
        ...     _ = (stage / "pair.txt").write_text("0\\n")
        >>> os.listdir(scene), len(os.listdir(os.path.dirname(scene)))
        (['pair.txt'], 1)
    """
    folder = Path(folder)
    if folder.is_symlink() or (folder.exists() and not folder.is_dir()):
        raise NotADirectoryError(f"{folder} exists and is not a plain folder; refusing to write into it")
    existing = _owned(folder, owned)
    if existing and not overwrite:
        raise FileExistsError(f"{folder / existing[0]} already exists; pass overwrite=True to replace {folder}")
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = _sibling(folder, "partial")
    staging.mkdir()
    try:
        yield staging
        _publish(staging, folder, owned, overwrite)
    finally:
        if os.path.lexists(staging):
            _remove(staging)


def _publish(staging: Path, folder: Path, owned: Sequence[str], overwrite: bool) -> None:
    """Move the staged entries into ``folder``, the replaced ones aside, then delete those."""
    if not os.path.lexists(folder):
        try:
            os.rename(staging, folder)
            return
        except OSError:
            if not folder.is_dir():
                raise  # not a concurrent creation: a real failure
    names = sorted({*owned, *(entry.name for entry in staging.iterdir())})
    replaced = _owned(folder, names)
    if replaced and not overwrite:
        raise FileExistsError(f"{folder / replaced[0]} already exists; pass overwrite=True to replace {folder}")
    backup = _sibling(folder, "old")
    backup.mkdir()
    moved_old, moved_new = [], []
    try:
        for name in replaced:
            os.rename(folder / name, backup / name)
            moved_old.append(name)
        for entry in sorted(staging.iterdir()):
            os.rename(entry, folder / entry.name)
            moved_new.append(entry.name)
    except BaseException:
        for name in reversed(moved_new):
            os.rename(folder / name, staging / name)
        for name in reversed(moved_old):
            os.rename(backup / name, folder / name)
        backup.rmdir()
        raise
    _remove(backup)
