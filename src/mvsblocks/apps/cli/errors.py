"""One-line messages for the errors of reading and writing files that reach the ``mvsblocks`` command.

A disk error (no space, a read-only file system, a folder where a file should be, no permission) is an
``OSError`` whose ``strerror`` and ``filename`` say what happened and where; :func:`disk_error_message`
puts them on one line. ``torch.save`` reports a failed write as a ``RuntimeError`` of its zip writer
(``[enforce fail at inline_container.cc:...] unexpected pos ...``) with the ``OSError`` only as its
context; :func:`is_write_failure` recognises it and :func:`disk_error_message` reads the ``OSError`` from
the chain. Errors raised by mvsblocks itself (``FileExistsError("... exists; pass --force")``) keep their
message.

Example:
    >>> import errno
    >>> disk_error_message(OSError(errno.ENOTDIR, "Not a directory", "notes.txt/scenes"))
    'Not a directory: notes.txt/scenes'
    >>> disk_error_message(OSError(errno.ENOSPC, "No space left on device"), target="soup.pt")
    'No space left on device: soup.pt'
    >>> disk_error_message(IsADirectoryError(errno.EISDIR, "Is a directory", ".a.tmp", None, "soup.pt"), "soup.pt")
    'Is a directory: soup.pt'
    >>> disk_error_message(FileExistsError("out.json exists; pass --force to replace it"))
    'out.json exists; pass --force to replace it'
"""

from __future__ import annotations

import errno
import os
from typing import Optional

__all__ = ["disk_error_message", "is_write_failure"]

#: what torch's zip writer (``PytorchStreamWriter``) says when the bytes it wrote did not all arrive
_WRITE_FAILURES = ("unexpected pos", "PytorchStreamWriter failed")
#: errors of a write whose ``filename`` is often unset (a write to an open file): the output is named instead
_WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG, errno.EIO})


def is_write_failure(error: BaseException) -> bool:
    """Whether ``error`` is ``torch.save``'s ``RuntimeError`` for bytes that could not be written."""
    return isinstance(error, RuntimeError) and any(text in str(error) for text in _WRITE_FAILURES)


def disk_error_message(error: BaseException, target: Optional[str] = None) -> str:
    """One line for ``error``: ``<strerror>: <path>`` for an ``OSError`` of the system, else its message.

    Args:
        error: an ``OSError``, or the ``RuntimeError`` of :func:`is_write_failure`.
        target: the file or folder the command writes, named when the error names no path.
    """
    cause = _os_error_in_chain(error)
    if cause is None:  # a write failure without its OSError (e.g. torch's C++ file writer)
        where = f": {target}" if target else ""
        return f"could not write the file (is the disk full, or read-only?){where} [{_first_line(error)}]"
    if not cause.strerror:  # raised by mvsblocks with a message of its own
        return _first_line(cause)
    paths = [os.fsdecode(name) for name in (cause.filename, cause.filename2) if name is not None]
    if len(paths) == 2 and target and _same_path(paths[1], target):
        paths = paths[1:]  # a rename of a temporary onto the output: the output is what the user named
    if paths:
        return f"{cause.strerror}: {' -> '.join(paths)}"
    if target and cause.errno in _WRITE_ERRNOS:
        return f"{cause.strerror}: {target}"
    return cause.strerror


def _same_path(a: str, b: str) -> bool:
    return os.path.abspath(a) == os.path.abspath(b)


def _os_error_in_chain(error: BaseException) -> Optional[OSError]:
    seen: set[int] = set()
    current: Optional[BaseException] = error
    while current is not None and id(current) not in seen:
        if isinstance(current, OSError):
            return current
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return None


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__
