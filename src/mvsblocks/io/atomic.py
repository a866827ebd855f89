"""Writes that never leave a half-written output: build it under a temporary name, then rename it in.

The one atomic writer of the package: checkpoints, PLY clouds, JSON files, depth maps, cams and the
scene layouts all go through it.

- :func:`atomic_file`: one file is written to a hidden sibling ``.{name}.{token}.partial``, flushed to
  the disk (``fsync``) and moved over the target with :func:`os.replace` (atomic on POSIX and Windows)
  once it is complete. Without ``overwrite`` it is linked in instead (:func:`os.link` fails if a file
  appeared there meanwhile), so a file created by someone else during the write is never replaced.
  ``sync_folder`` also flushes the folder, so the new name survives a power loss (checkpoints).
- :func:`atomic_write_text`: a text file (JSON, JSON lines) through :func:`atomic_file`.
- :func:`staged_dir`: a folder's entries (a scene's ``images/``, ``cams/``, ``pair.txt``, ...) are
  written into a hidden sibling folder ``.{name}.{token}.partial``. When it is complete, a new folder
  is renamed into place; an existing one has the entries being replaced renamed aside into
  ``.{name}.{token}.old``, the new entries renamed in, and the old ones deleted. Entries the writer does
  not own (a user's notes, a reconstruction) are kept.

If anything fails (an exception, a full disk) before the swap, the old output is untouched and the
temporary output is removed; if a rename of the swap fails, the renames done so far are undone.

Only regular files (and, for :func:`staged_dir`, folders) are ever replaced. A target that exists and is
a FIFO, a device node or a socket is refused with :class:`NotARegularFileError` before anything is
written (``--output /dev/null --force`` as root must not replace ``/dev/null``); a folder given as a
file target raises ``IsADirectoryError``. A symbolic link is replaced itself, never written through:
one to a regular file (or a dangling one) becomes the new regular file and its target is untouched; one
to a folder or a special file (``/dev/stdout``) is refused like its target. Symbolic links among the
entries :func:`staged_dir` replaces are removed, never followed.
"""

from __future__ import annotations

import os
import secrets
import shutil
import stat
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

from mvsblocks.io._common import PathLike

__all__ = ["NotARegularFileError", "atomic_file", "atomic_write_text", "check_file_target", "staged_dir"]

_KINDS = ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))  # fmt: skip


class NotARegularFileError(FileExistsError, ValueError):
    """The target exists and is not a regular file (a FIFO, a device node, a socket): it is never replaced.

    Both a ``FileExistsError`` (an ``OSError``) and a ``ValueError``, as :class:`io.UnsupportedOperation` is.
    """


def _sibling(path: Path, suffix: str, within: Optional[Path] = None) -> Path:
    folder = path.parent if within is None else within
    return folder / f".{path.name}.{secrets.token_hex(6)}.{suffix}"


def _special_kind(path: Path) -> Optional[str]:
    """What ``path`` is if it exists and is neither a regular file, a folder nor a link to one; else None."""
    try:
        mode = os.stat(path).st_mode  # through a link: a link to a FIFO is refused like the FIFO
    except (FileNotFoundError, NotADirectoryError):
        return None  # missing, or a dangling link (replaced itself)
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return None
    kind = next((name for test, name in _KINDS if test(mode)), "a special file")
    return f"{kind} (through the symbolic link {path})" if path.is_symlink() else kind


def check_file_target(path: PathLike, overwrite: bool) -> None:
    """Raise unless a regular file may be written to ``path`` (replacing one there only with ``overwrite``).

    The rules of the module docstring: a missing path or a regular file (a symbolic link to one is
    replaced itself) is fine; anything else is refused, whatever ``overwrite`` says.

    Raises:
        IsADirectoryError: ``path`` is a folder (or a link to one).
        NotARegularFileError: (a ``FileExistsError`` and a ``ValueError``) ``path`` is a FIFO, a device
            node, a socket, or a link to one.
        FileExistsError: ``path`` exists and ``overwrite`` is False.

    Example:
        >>> check_file_target("/dev/null", overwrite=True)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        mvsblocks.io.atomic.NotARegularFileError: /dev/null exists and is not a regular file (a character ...
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a directory; expected a file path to write")
    kind = _special_kind(path)
    if kind is not None:
        raise NotARegularFileError(f"{path} exists and is not a regular file ({kind}); refusing to replace it")
    if os.path.lexists(path) and not overwrite:
        raise FileExistsError(f"{path} already exists; pass overwrite=True to replace it")


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    elif os.path.lexists(path):
        path.unlink()


@contextmanager
def atomic_file(path: PathLike, overwrite: bool, *, sync_folder: bool = False) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path`` atomically.

    Args:
        path: the file to create (parent folders are created).
        overwrite: replace an existing file. Without it, a file that appears at ``path`` while the
            temporary one is written is not replaced either (``FileExistsError``).
        sync_folder: also ``fsync`` the folder after the rename (the file itself always is).

    Raises:
        IsADirectoryError: ``path`` is a folder.
        NotARegularFileError: ``path`` is a FIFO, a device node or a socket (see :func:`check_file_target`;
            checked again just before the rename).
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
    check_file_target(path, overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = _sibling(path, "partial")
    try:
        yield temporary
        _fsync(temporary)  # the content reaches the disk before the name does
        check_file_target(path, overwrite=True)  # nothing special appeared there meanwhile
        _publish_file(temporary, path, overwrite)
        if sync_folder:
            _fsync_folder(path.parent)
    finally:
        if os.path.lexists(temporary):
            _remove(temporary)


def atomic_write_text(text: str, path: PathLike, overwrite: bool = True) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through :func:`atomic_file`; return ``path``.

    Example:
        >>> import tempfile, os
        >>> path = atomic_write_text('{"a": 1}', os.path.join(tempfile.mkdtemp(), "config.json"))
        >>> path.read_text()
        '{"a": 1}'
    """
    path = Path(path)
    with atomic_file(path, overwrite) as temporary:
        temporary.write_text(text, encoding="utf-8")
    return path


def _publish_file(temporary: Path, path: Path, overwrite: bool) -> None:
    if overwrite:
        os.replace(temporary, path)
        return
    try:
        os.link(temporary, path)  # atomic, and fails if `path` exists
    except FileExistsError:
        raise FileExistsError(f"{path} already exists; pass overwrite=True to replace it") from None
    except OSError:  # no hard links on this file system
        if os.path.lexists(path):
            raise FileExistsError(f"{path} already exists; pass overwrite=True to replace it") from None
        os.replace(temporary, path)


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_folder(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without folder file descriptors
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def _owned(folder: Path, names: Sequence[str]) -> list:
    """The entries of ``names`` that exist in ``folder``; a special file among them is refused."""
    existing = [name for name in names if os.path.lexists(folder / name)]
    for name in existing:
        mode = os.lstat(folder / name).st_mode
        if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode) or stat.S_ISLNK(mode)):
            raise NotARegularFileError(
                f"{folder / name} exists and is not a regular file ({_special_kind(folder / name)}); "
                "refusing to replace it"
            )
    return existing


@contextmanager
def staged_dir(folder: PathLike, owned: Sequence[str], overwrite: bool, *, inside: bool = False) -> Iterator[Path]:
    """Yield an empty staging folder; on success its entries replace those of ``folder``.

    Args:
        folder: the output folder (created if missing; its parent is created too).
        owned: the entry names the writer owns inside ``folder``; existing ones are replaced (with
            ``overwrite``), all others are kept. Whatever the staging folder holds is owned as well.
        overwrite: replace existing owned entries; without it they raise ``FileExistsError`` before
            anything is written.
        inside: keep the staging and backup folders inside ``folder`` (hidden, named
            ``.{folder name}.{token}.partial`` and ``.old``) instead of beside it: for a folder the
            writer holds a lock on, or whose parent it may not write to. ``owned`` must not name them.

    Raises:
        FileExistsError: owned entries exist and ``overwrite`` is False.
        NotARegularFileError: an existing owned entry is a FIFO, a device node or a socket.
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
    (folder if inside else folder.parent).mkdir(parents=True, exist_ok=True)
    within = folder if inside else None
    staging = _sibling(folder, "partial", within)
    staging.mkdir()
    try:
        yield staging
        _publish(staging, folder, owned, overwrite, within)
    finally:
        if os.path.lexists(staging):
            _remove(staging)


def _publish(staging: Path, folder: Path, owned: Sequence[str], overwrite: bool, within: Optional[Path]) -> None:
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
    backup = _sibling(folder, "old", within)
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
