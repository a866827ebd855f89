"""What a reconstruction was made from: a fingerprint of its input files, kept in its manifest.

The fingerprint maps the resolved absolute path of every input file to
``{"size": bytes, "mtime_ns": int, "sha256": hex digest of the whole content}``. The files are the
user's own (never a converted copy):

- an evaluation-layout scan: ``pair.txt``, and the image and cam of every view a depth map is made
  from (each reference with a source view, and its first ``num_views - 1`` sources);
- a COLMAP model: the ``cameras``, ``images`` and ``points3D`` files it is read from (``.txt`` if
  ``cameras.txt`` exists, else ``.bin``) and every image the model names, in its image folder;
- a folder of photos: every photo (the SfM model made from them is an output, in ``{out}/sfm``);
- and, for a network run with a ``checkpoint``, that file (the reconstruction adds it).

Two fingerprints agree when they list the same files with the same size and ``sha256``; ``mtime_ns``
is recorded for the reader but not compared, so a ``touch``, a copy or a checkout that keeps the
content still resumes. Hashing every file costs about a second per 500 MB read.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from mvsblocks.apps.reconstruct.sfm import find_photos
from mvsblocks.apps.reconstruct.sources import COLMAP, PHOTOS, SceneInput
from mvsblocks.io import ViewPair, eval_view_files, read_images_binary, read_images_text

__all__ = ["MODEL_NAMES", "changed_files", "describe_changes", "fingerprint", "input_files"]

#: The files of a COLMAP sparse model, without their ``.txt`` (TEXT) or ``.bin`` (BINARY) suffix.
MODEL_NAMES = ("cameras", "images", "points3D")
#: The fields two records must share to be the same input.
_COMPARED = ("size", "sha256")
_CHUNK = 1 << 20


def _record(path: Path) -> dict[str, Any]:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        stat = os.fstat(handle.fileno())
        for chunk in iter(lambda: handle.read(_CHUNK), b""):
            digest.update(chunk)
    return {"size": stat.st_size, "mtime_ns": stat.st_mtime_ns, "sha256": digest.hexdigest()}


def fingerprint(paths: Iterable[Path]) -> dict[str, dict[str, Any]]:
    """``{resolved path: {"size", "mtime_ns", "sha256"}}`` of ``paths`` (see the module docstring).

    Raises:
        FileNotFoundError: a file is missing.

    Example:
        >>> import tempfile, pathlib
        >>> path = pathlib.Path(tempfile.mkdtemp()) / "pair.txt"
        >>> _ = path.write_text("0\\n")
        >>> record = fingerprint([path])[str(path.resolve())]
        >>> record["size"], record["sha256"][:12]
        (2, '9a271f2a916b')
    """
    return {str(path.resolve()): _record(path) for path in sorted({Path(p).resolve() for p in paths})}


def changed_files(old: Mapping[str, Any], new: Mapping[str, Mapping[str, Any]]) -> list[tuple[str, str]]:
    """``[(path, "changed" | "removed" | "added"), ...]``: how ``new`` differs from ``old``, sorted by path.

    Example:
        >>> old = {"a": {"size": 1, "sha256": "x"}, "b": {"size": 1, "sha256": "y"}}
        >>> changed_files(old, {"a": {"size": 1, "sha256": "z", "mtime_ns": 5}, "c": {"size": 2, "sha256": "w"}})
        [('a', 'changed'), ('b', 'removed'), ('c', 'added')]
    """
    changes = []
    for path in sorted({*old, *new}):
        if path not in new:
            changes.append((path, "removed"))
        elif path not in old:
            changes.append((path, "added"))
        elif not isinstance(old[path], Mapping) or any(old[path].get(k) != new[path][k] for k in _COMPARED):
            changes.append((path, "changed"))
    return changes


def describe_changes(changes: Sequence[tuple[str, str]], limit: int = 3) -> str:
    """The first ``limit`` changes in words, e.g. ``"/scan/pair.txt changed, and 2 more files"``."""
    words = ", ".join(f"{path} {how}" for path, how in changes[:limit])
    rest = len(changes) - limit
    return words + (f", and {rest} more file{'s' * (rest > 1)}" if rest > 0 else "")


def _eval_files(scan_dir: Path, pairs: Sequence[ViewPair], num_views: int) -> list[Path]:
    views = set()
    for pair in pairs:
        sources = pair.src_views[: num_views - 1]
        if sources:
            views.update((pair.ref_view, *sources))
    files = [scan_dir / "pair.txt"]
    for view in sorted(views):
        view_files = eval_view_files(scan_dir.parent, scan_dir.name, view)
        files += [view_files.image, view_files.cam]
    return files


def _model_files(sparse_dir: Path, image_dir: Path) -> list[Path]:
    """The model files COLMAP input reads (TEXT if ``cameras.txt`` exists, else BINARY) and its images."""
    ext = "txt" if (sparse_dir / "cameras.txt").is_file() else "bin"
    read = read_images_text if ext == "txt" else read_images_binary
    images = read(sparse_dir / f"images.{ext}")
    model = [sparse_dir / f"{name}.{ext}" for name in MODEL_NAMES]
    return model + [image_dir / image.name for image in images.values()]


def input_files(source: SceneInput, pairs: Sequence[ViewPair], num_views: int) -> list[Path]:
    """The user's files a reconstruction of ``source`` reads (see the module docstring).

    Args:
        source: the recognised input.
        pairs: the scan's ``pair.txt`` (unused for a COLMAP model).
        num_views: the reference and at most ``num_views - 1`` sources per depth map.

    Raises:
        FileNotFoundError: a view's image or a model file is missing (naming it).
        DataFormatError: a malformed ``images`` file of the model.
    """
    if source.kind == COLMAP:
        return _model_files(Path(source.path), Path(source.images))
    if source.kind == PHOTOS:
        return [Path(source.path) / name for name in find_photos(Path(source.path))]
    return _eval_files(Path(source.path), pairs, num_views)
