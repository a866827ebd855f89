"""The output folder of a reconstruction: its layout, its manifest, and when it may be written.

Layout (view ids are those of the input's ``pair.txt``)::

    {out}/reconstruct.json              what produced the folder (input, options, inputs) and, under
                                        "report", what the run found (ranges, fusion filter counts, time)
    {out}/pair.txt, image_names.txt     the view selection used (and the COLMAP image names)
    {out}/ranges.json                   the depth range of each view and how it was chosen
    {out}/sfm/                          a photo folder's SfM: database.db and the model sparse/0
    {out}/images/{view:08d}.png         the reference image at the network resolution
    {out}/cams/{view:08d}_cam.txt       its camera at that resolution (and its depth sweep)
    {out}/depths/{view:08d}.pfm         the estimated depth
    {out}/confidence/{view:08d}.pfm     the final stage's photometric confidence
    {out}/previews/{view:08d}_depth.png a colour-mapped depth
    {out}/fused.ply                     the fused, coloured point cloud

So ``{out}`` is itself an evaluation-layout scan (its ``depths/`` holding the estimates). Every file is
written atomically (a complete file appears under its final name, or none).

The folder's lifecycle (the caller holds its lock, :func:`mvsblocks.apps.reconstruct.lock.lock_folder`):

- The manifest records the run (input, options) and, under ``"inputs"``, a fingerprint of every input
  file (:mod:`mvsblocks.apps.reconstruct.fingerprint`). A folder whose manifest matches the run and whose
  inputs are unchanged is resumed; if the inputs changed, the run is refused (``--force`` recomputes).
  A manifest written before fingerprints existed is resumed with a warning and gets one.
- Any other non-empty folder is refused unless ``force`` is given. With ``force``, the new run is
  staged in a hidden folder inside ``{out}`` and swapped in only when it succeeds
  (:func:`mvsblocks.io.staged_dir`): a failed or interrupted run leaves the old outputs as they
  were. Only the entries listed in :data:`OWNED` are replaced; an owned entry that is a FIFO, a device
  node or a socket is refused, never replaced.
- The lock and the writer's own temporary entries (``.{name}.{token}.partial`` / ``.old``, the part files of
  a fusion, :mod:`mvsblocks.apps.reconstruct.fused_cloud`, included) are not "other files"; ``.partial`` ones
  left by a killed run (or a killed rank of a sharded run) are removed.
"""

from __future__ import annotations

import json
import logging
import os
import re
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Mapping, NamedTuple

from mvsblocks.apps.reconstruct.fingerprint import changed_files, describe_changes
from mvsblocks.apps.reconstruct.lock import LOCK_NAME
from mvsblocks.io import atomic_file, staged_dir
from mvsblocks.io.atomic import check_file_target

__all__ = [
    "INPUTS", "MANIFEST", "OWNED", "REPORT", "OutputFolder", "OutputPaths", "check_out_dir", "open_out_dir",
    "write_report",
]  # fmt: skip

logger = logging.getLogger(__name__)

#: The manifest's file name.
MANIFEST = "reconstruct.json"
#: The manifest's key for the fingerprint of the inputs (left out when runs are compared).
INPUTS = "inputs"
#: The manifest's key for what the run found (ranges, fusion counts, timings), added when it ends; also
#: left out when runs are compared.
REPORT = "report"
#: The entries a reconstruction owns inside its output folder (``force`` replaces only these).
OWNED = (
    MANIFEST, "pair.txt", "image_names.txt", "ranges.json", "images", "cams", "depths", "confidence", "previews",
    "fused.ply", "sfm",
)  # fmt: skip
#: The owned entries that are files (the others are folders).
_OWNED_FILES = (MANIFEST, "pair.txt", "image_names.txt", "ranges.json", "fused.ply")
#: The names of the writers' temporaries: :func:`~mvsblocks.io.atomic_file`'s (which every file writer,
#: ``write_ply`` included, goes through) and :func:`~mvsblocks.io.staged_dir`'s (``.partial``, ``.old``).
_TEMPORARY = re.compile(r"\..+\.[0-9a-f]{12}\.(?:partial|old)")


class OutputPaths(NamedTuple):
    """The files of one view in the output folder (see the module docstring)."""

    image: Path
    cam: Path
    depth: Path
    confidence: Path
    preview: Path

    @classmethod
    def of(cls, out_dir: Path, view: int) -> OutputPaths:
        """The paths of ``view`` under ``out_dir``."""
        stem = f"{int(view):08d}"
        return cls(
            out_dir / "images" / f"{stem}.png",
            out_dir / "cams" / f"{stem}_cam.txt",
            out_dir / "depths" / f"{stem}.pfm",
            out_dir / "confidence" / f"{stem}.pfm",
            out_dir / "previews" / f"{stem}_depth.png",
        )

    def complete(self) -> bool:
        """Whether every file of the view exists (written atomically, so existing means complete)."""
        return all(path.is_file() for path in self)


class OutputFolder(NamedTuple):
    """Where a run writes.

    Attributes:
        path: the output folder itself, or the staging folder inside it that replaces its outputs
            when the run succeeds (``force`` over earlier outputs).
        resumed: whether the run continues an earlier run's outputs.
    """

    path: Path
    resumed: bool


def _read_manifest(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def check_out_dir(out_dir: Path, input_path: Path) -> None:
    """Refuse an output folder that holds the input or is not a folder (before anything is created there).

    Raises:
        NotADirectoryError: ``out_dir`` exists and is not a folder.
        ValueError: ``out_dir`` is, or contains, the input.
    """
    out, source = out_dir.resolve(), input_path.resolve()
    if out == source or source.is_relative_to(out):
        raise ValueError(f"the output folder {out_dir} holds the input {input_path}; choose another output folder")
    if os.path.lexists(out_dir) and not out_dir.is_dir():
        raise NotADirectoryError(f"{out_dir} exists and is not a folder")


def _is_temporary(name: str) -> bool:
    return name == LOCK_NAME or _TEMPORARY.fullmatch(name) is not None


def _leftovers(out_dir: Path) -> Iterator[Path]:
    """The temporaries at the top of ``out_dir`` and in its owned folders (``depths/`` ...)."""
    folders = [out_dir] + [out_dir / name for name in OWNED if (out_dir / name).is_dir()]
    for folder in folders:
        yield from (entry for entry in sorted(folder.iterdir()) if _TEMPORARY.fullmatch(entry.name))


def _remove_leftovers(out_dir: Path) -> None:
    """Delete the ``.partial`` temporaries a killed run left in ``out_dir`` (the caller holds the lock)."""
    for entry in _leftovers(out_dir):
        if entry.name.endswith(".old"):  # staged_dir's backup: the swap of a --force run was cut short
            logger.warning("%s holds outputs an interrupted --force run moved aside; delete it if unneeded", entry)
            continue
        logger.info("removing %s, left by an interrupted run", entry)
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()


def _check_owned_kinds(out_dir: Path) -> None:
    """Refuse, before anything is computed, owned names a run could not replace with what it writes there.

    A file name (``fused.ply``) must hold a regular file (:func:`~mvsblocks.io.atomic.check_file_target`),
    a folder name (``depths``) a folder: never a FIFO, a device node or a socket.
    """
    for name in OWNED:
        path = out_dir / name
        if name in _OWNED_FILES:
            check_file_target(path, overwrite=True)
        elif os.path.lexists(path) and not path.is_dir():
            raise NotADirectoryError(f"{path} is not a folder, where a reconstruction writes one; move it away")


def _write_manifest(folder: Path, manifest: Mapping[str, Any], overwrite: bool = False) -> None:
    with atomic_file(folder / MANIFEST, overwrite=overwrite) as temporary:
        temporary.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n", encoding="utf-8")


def write_report(folder: Path, report: Mapping[str, Any]) -> None:
    """Add ``report`` (JSON-ready) to the manifest in ``folder`` under :data:`REPORT` (atomically)."""
    manifest = _read_manifest(folder / MANIFEST)
    if not isinstance(manifest, dict):
        raise ValueError(f"{folder / MANIFEST} is missing or unreadable; cannot record the run's report")
    _write_manifest(folder, {**manifest, REPORT: json.loads(json.dumps(report))}, overwrite=True)


def _run_of(manifest: Mapping[str, Any]) -> dict[str, Any]:
    """The manifest without the fingerprint of the inputs and the report: what a run is."""
    return {key: value for key, value in manifest.items() if key not in (INPUTS, REPORT)}


def _can_resume(out_dir: Path, previous: Any, manifest: Mapping[str, Any]) -> bool:
    """Whether ``previous`` is this run's manifest with the same inputs (refusing changed inputs)."""
    if not isinstance(previous, dict) or _run_of(previous) != _run_of(manifest):
        return False
    if INPUTS not in previous:
        logger.warning(
            "%s was made before input fingerprints were recorded: its inputs cannot be checked; "
            "recording them now (pass --force to recompute)",
            out_dir,
        )
        _write_manifest(out_dir, manifest, overwrite=True)
        return True
    changes = changed_files(previous[INPUTS] if isinstance(previous[INPUTS], dict) else {}, manifest[INPUTS])
    if changes:
        raise FileExistsError(
            f"the input changed since the outputs in {out_dir} were made ({describe_changes(changes)}); "
            "pass --force to recompute"
        )
    return True


@contextmanager
def open_out_dir(
    out_dir: Path, manifest: Mapping[str, Any], inputs: Mapping[str, Any], force: bool
) -> Iterator[OutputFolder]:
    """Make ``out_dir`` ready for the run described by ``manifest``; yield where it writes.

    The caller holds the folder's lock and has called :func:`check_out_dir`. Leaving the ``with`` block
    normally publishes a staged run (the old outputs are deleted only then); an exception (Ctrl-C
    included) discards it, and the old outputs stay as they were.

    Args:
        out_dir: the output folder (it exists: the lock is in it).
        manifest: a JSON-ready description of the run (input and every option that changes the outputs).
        inputs: the fingerprint of its input files (:func:`~mvsblocks.apps.reconstruct.fingerprint.fingerprint`).
        force: replace the outputs of another run (or recompute those of this run).

    Raises:
        FileExistsError: ``out_dir`` is not empty and holds no run with this manifest, or its inputs
            changed since (the message names ``--force``).
        NotARegularFileError: an owned entry is a FIFO, a device node or a socket (never replaced).
        IsADirectoryError, NotADirectoryError: an owned file name holds a folder, or an owned folder
            name something else.
    """
    manifest = json.loads(json.dumps({**manifest, INPUTS: inputs}))  # as it reads back
    _remove_leftovers(out_dir)
    _check_owned_kinds(out_dir)
    entries = sorted(p.name for p in out_dir.iterdir() if not _is_temporary(p.name))
    previous = _read_manifest(out_dir / MANIFEST)
    if entries and not force and _can_resume(out_dir, previous, manifest):
        logger.info("resuming the reconstruction in %s", out_dir)
        yield OutputFolder(out_dir, True)
        return
    if entries and not force:
        what = "another reconstruction" if previous is not None else f"other files ({', '.join(entries[:3])})"
        raise FileExistsError(
            f"{out_dir} already holds {what}; pass --force (force=True) to replace its outputs, "
            "or choose another output folder"
        )
    if not any(name in OWNED for name in entries):
        _write_manifest(out_dir, manifest)
        yield OutputFolder(out_dir, False)
        return
    logger.warning("replacing the outputs in %s once this run succeeds (force)", out_dir)
    with staged_dir(out_dir, OWNED, overwrite=True, inside=True) as stage:
        _write_manifest(stage, manifest)
        yield OutputFolder(stage, False)
