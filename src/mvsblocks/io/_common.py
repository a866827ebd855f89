"""Small helpers shared by the readers and writers (private): path types, file checks, conversions."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Union

import numpy as np

__all__ = ["PathLike", "existing_file", "format_float", "to_numpy"]

PathLike = Union[str, "os.PathLike[str]"]


def existing_file(path: PathLike) -> Path:
    """Return ``path`` as a :class:`Path`; raise ``FileNotFoundError`` naming it if it is not a file."""
    path = Path(path)
    if not path.is_file():
        what = "is a directory, not a file" if path.is_dir() else "does not exist"
        raise FileNotFoundError(f"{path} {what}")
    return path


def to_numpy(array: Any) -> np.ndarray:
    """Convert a numpy array, a torch tensor (any device, with or without grad) or a sequence to numpy."""
    if hasattr(array, "detach") and hasattr(array, "cpu"):
        array = array.detach().cpu().numpy()
    return np.asarray(array)


def format_float(value: float) -> str:
    """Shortest text that reads back to exactly ``value``."""
    return repr(float(value))
