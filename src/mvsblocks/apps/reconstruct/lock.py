"""One run per output folder: an exclusive lock file that names the process holding it.

The lock is the file ``{folder}/.mvsblocks.lock`` (:data:`LOCK_NAME`), created with
``O_CREAT | O_EXCL`` (so exactly one of two racing runs creates it) and holding the JSON record
``{"pid": int, "host": str, "token": str, "created": float}`` of its holder. A run that finds it:

- refuses with :class:`FolderLockedError` naming the holder's pid and host and the lock's path, when
  the holder may be running: a live pid on this host, any pid on another host (its liveness cannot be
  checked from here), or a lock that cannot be read (a holder still writing its record);
- removes it with a logged warning and takes it, when it is stale: written on this host by a process
  that is gone (``os.kill(pid, 0)`` raises ``ProcessLookupError``), e.g. a run killed with ``kill -9``.

The holder deletes the lock when it is done (the context manager of :func:`lock_folder`, on success
and on any exception, ``KeyboardInterrupt`` included), and only if the file still holds its own token.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import secrets
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Optional

from mvsblocks.io._common import PathLike

__all__ = ["LOCK_NAME", "FolderLockedError", "lock_folder"]

logger = logging.getLogger(__name__)

#: The lock file's name inside the locked folder.
LOCK_NAME = ".mvsblocks.lock"
#: How long a lock that cannot be read yet is re-read (its holder may be writing it), in seconds.
_UNREADABLE_WAIT_S = 0.5


class FolderLockedError(FileExistsError):
    """The folder is locked by another run (``path``: the lock file; ``holder``: its record or ``None``)."""

    def __init__(self, message: str, path: Path, holder: Optional[dict[str, Any]]) -> None:
        super().__init__(message)
        self.path = path
        self.holder = holder


def _record() -> dict[str, Any]:
    return {"pid": os.getpid(), "host": socket.gethostname(), "token": secrets.token_hex(16), "created": time.time()}


def _create(path: Path, record: dict[str, Any]) -> bool:
    """Create ``path`` holding ``record``; False if it already exists."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        return False
    with open(fd, "w", encoding="utf-8") as handle:
        handle.write(json.dumps(record) + "\n")
        handle.flush()
        os.fsync(handle.fileno())
    return True


def _read(path: Path) -> Optional[dict[str, Any]]:
    """The lock's record, or ``None`` if it is unreadable or not a record (``FileNotFoundError`` if gone)."""
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise
    except (OSError, ValueError):
        return None
    valid = isinstance(record, dict) and isinstance(record.get("pid"), int) and isinstance(record.get("host"), str)
    return record if valid else None


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this host (one of another user counts)."""
    if pid <= 0:
        return True  # not a process id: never treat it as gone
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _stale(record: dict[str, Any]) -> bool:
    return record["host"] == socket.gethostname() and not _alive(record["pid"])


def _refusal(folder: Path, path: Path, holder: Optional[dict[str, Any]]) -> FolderLockedError:
    if holder is None:
        who = f"another run (its lock {path} cannot be read)"
    else:
        who = f"another run, pid {holder['pid']} on host {holder['host']} (lock {path})"
    return FolderLockedError(
        f"{folder} is in use by {who}; wait for that run to finish, or choose another output folder. "
        f"If no run is using {folder}, delete {path}",
        path,
        holder,
    )


def _holder(path: Path) -> Optional[dict[str, Any]]:
    """The record of an existing lock, re-read for a moment while it cannot be read."""
    deadline = time.monotonic() + _UNREADABLE_WAIT_S
    holder = _read(path)
    while holder is None and time.monotonic() < deadline:
        time.sleep(0.05)
        holder = _read(path)
    return holder


def _acquire(folder: Path, path: Path, record: dict[str, Any]) -> None:
    for _ in range(3):  # the lock may be released or broken between the tries
        if _create(path, record):
            return
        try:
            holder = _holder(path)
        except FileNotFoundError:
            continue  # released meanwhile
        if holder is None or not _stale(holder):
            raise _refusal(folder, path, holder)
        logger.warning(
            "removing the stale lock %s: its run (pid %d on %s) is gone", path, holder["pid"], holder["host"]
        )
        _remove_if_held(path, holder.get("token"))
    try:
        holder = _read(path)
    except FileNotFoundError:
        holder = None
    raise _refusal(folder, path, holder)


def _remove_if_held(path: Path, token: Any) -> bool:
    """Delete the lock if it still holds ``token`` (never a lock another run took meanwhile); whether it did."""
    try:
        current = _read(path)
    except FileNotFoundError:
        return False
    if current is None or current.get("token") != token:
        return False
    path.unlink(missing_ok=True)
    return True


@contextmanager
def lock_folder(folder: PathLike) -> Iterator[Path]:
    """Hold the lock of ``folder`` (created if missing) for the ``with`` block; yield the lock's path.

    A folder this call created is removed again on exit if it is then empty (a run that failed before
    writing anything leaves no trace).

    Raises:
        FolderLockedError: (a ``FileExistsError``) another run holds the lock (see the module docstring).
        NotADirectoryError: ``folder`` exists and is not a folder.

    Example:
        >>> import tempfile, os
        >>> folder = os.path.join(tempfile.mkdtemp(), "out")
        >>> with lock_folder(folder) as lock:
        ...     lock.name, json.loads(lock.read_text())["pid"] == os.getpid()
        ('.mvsblocks.lock', True)
        >>> os.path.exists(folder)
        False
    """
    folder = Path(folder)
    if os.path.lexists(folder) and not folder.is_dir():
        raise NotADirectoryError(f"{folder} exists and is not a folder")
    created = not os.path.lexists(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK_NAME
    record = _record()
    try:
        _acquire(folder, path, record)
    except BaseException:
        _remove_if_created(folder, created)
        raise
    try:
        yield path
    finally:
        _release(path, record["token"])
        _remove_if_created(folder, created)


def _release(path: Path, token: str) -> None:
    if not _remove_if_held(path, token):
        logger.warning("the lock %s is no longer this run's; leaving it", path)


def _remove_if_created(folder: Path, created: bool) -> None:
    if created:
        with contextlib.suppress(OSError):  # not empty: the run wrote something
            folder.rmdir()
