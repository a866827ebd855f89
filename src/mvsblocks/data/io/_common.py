"""Small path helpers shared by the readers and writers (private)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, List, Tuple, Union

import numpy as np

__all__ = ["PathLike", "existing_file", "format_float", "output_file", "text_lines", "to_numpy"]

PathLike = Union[str, "os.PathLike[str]"]


def existing_file(path: PathLike) -> Path:
    """Return ``path`` as a :class:`Path`; raise ``FileNotFoundError`` naming it if it is not a file."""
    path = Path(path)
    if not path.is_file():
        what = "is a directory, not a file" if path.is_dir() else "does not exist"
        raise FileNotFoundError(f"{path} {what}")
    return path


def output_file(path: PathLike, overwrite: bool) -> Path:
    """Return ``path`` ready to be written: refuse to replace a file unless ``overwrite``; create parents."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a directory; expected a file path to write")
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} already exists; pass overwrite=True to replace it")
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def text_lines(path: PathLike) -> List[Tuple[int, str]]:
    """The stripped lines of a text file as ``(line_number, text)``, 1-based, blank lines dropped."""
    path = existing_file(path)
    with open(path, encoding="utf-8") as handle:
        return [(i + 1, line.strip()) for i, line in enumerate(handle) if line.strip()]


def to_numpy(array: Any) -> np.ndarray:
    """Convert a numpy array, a torch tensor (any device, with or without grad) or a sequence to numpy."""
    if hasattr(array, "detach") and hasattr(array, "cpu"):
        array = array.detach().cpu().numpy()
    return np.asarray(array)


def format_float(value: float) -> str:
    """Shortest text that reads back to exactly ``value``."""
    return repr(float(value))
