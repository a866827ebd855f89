"""The output folder of a reconstruction: its layout, its manifest, and when it may be written.

Layout (view ids are those of the input's ``pair.txt``)::

    {out}/reconstruct.json              what produced the folder (input, options)
    {out}/pair.txt, image_names.txt     the view selection used (and the COLMAP image names)
    {out}/images/{view:08d}.png         the reference image at the network resolution
    {out}/cams/{view:08d}_cam.txt       its camera at that resolution (and its depth sweep)
    {out}/depths/{view:08d}.pfm         the estimated depth
    {out}/confidence/{view:08d}.pfm     the final stage's photometric confidence
    {out}/previews/{view:08d}_depth.png a colour-mapped depth
    {out}/fused.ply                     the fused, coloured point cloud

So ``{out}`` is itself an evaluation-layout scan (its ``depths/`` holding the estimates). Every file is
written atomically (a complete file appears under its final name, or none). A folder whose manifest
matches the current run is resumed; any other non-empty folder is refused unless ``force`` is given,
which deletes only the entries listed in :data:`OWNED`.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
from pathlib import Path
from typing import Any, Mapping, NamedTuple

from mvsblocks.data.io import atomic_file

__all__ = ["MANIFEST", "OWNED", "OutputPaths", "prepare_out_dir"]

logger = logging.getLogger(__name__)

#: The manifest's file name.
MANIFEST = "reconstruct.json"
#: The entries a reconstruction owns inside its output folder (``force`` removes only these).
OWNED = (MANIFEST, "pair.txt", "image_names.txt", "images", "cams", "depths", "confidence", "previews", "fused.ply")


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


def _read_manifest(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _check_not_input(out_dir: Path, input_path: Path) -> None:
    out, source = out_dir.resolve(), input_path.resolve()
    if out == source or source.is_relative_to(out):
        raise ValueError(f"the output folder {out_dir} holds the input {input_path}; choose another output folder")


def _clear(out_dir: Path) -> None:
    for name in OWNED:
        path = out_dir / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif os.path.lexists(path):
            path.unlink()


def prepare_out_dir(out_dir: Path, input_path: Path, manifest: Mapping[str, Any], force: bool) -> bool:
    """Make ``out_dir`` ready for the run described by ``manifest``; return whether it resumes one.

    Args:
        out_dir: the output folder (created if missing).
        input_path: the reconstruction input (the output may not contain it).
        manifest: a JSON-ready description of the run (input and every option that changes the outputs).
        force: replace the outputs of another run.

    Raises:
        FileExistsError: ``out_dir`` is not empty and holds no run with this manifest (the message
            names ``--force``).
        NotADirectoryError: ``out_dir`` exists and is not a folder.
        ValueError: ``out_dir`` is, or contains, the input.
    """
    _check_not_input(out_dir, input_path)
    if os.path.lexists(out_dir) and not out_dir.is_dir():
        raise NotADirectoryError(f"{out_dir} exists and is not a folder")
    manifest = json.loads(json.dumps(manifest))  # as it reads back
    entries = sorted(p.name for p in out_dir.iterdir()) if out_dir.is_dir() else []
    previous = _read_manifest(out_dir / MANIFEST)
    if entries and previous == manifest and not force:
        logger.info("resuming the reconstruction in %s", out_dir)
        return True
    if entries and not force:
        what = "another reconstruction" if previous is not None else f"other files ({', '.join(entries[:3])})"
        raise FileExistsError(
            f"{out_dir} already holds {what}; pass --force (force=True) to replace its outputs, "
            "or choose another output folder"
        )
    if entries:
        logger.warning("replacing the outputs in %s (force)", out_dir)
        _clear(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with atomic_file(out_dir / MANIFEST, overwrite=False) as temporary:
        temporary.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return False
