"""Which samples an MVS folder offers: its scans, and per scan the (reference, sources, light) tuples of ``pair.txt``.

Layouts (see :mod:`mvsblocks.io.layout` for the file names): ``"dtu_train"`` (one ``pair.txt`` for
all scans, every sample repeated per DTU light) and ``"eval"`` (one ``pair.txt`` per scan, light 0).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import List, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from mvsblocks.io import (
    DataFormatError,
    ViewFiles,
    check_name,
    dtu_pair_file,
    dtu_view_files,
    eval_pair_file,
    eval_view_files,
    read_cam,
    read_pair,
)
from mvsblocks.io.errors import read_text_lines

__all__ = [
    "DTU_NUM_LIGHTS",
    "LAYOUTS",
    "SampleSpec",
    "ScanSpec",
    "check_lights",
    "check_sample_files",
    "list_samples",
    "resolve_scans",
    "sample_view_files",
]

#: The folder layouts :class:`~mvsblocks.data.MVSDataset` reads.
LAYOUTS = ("dtu_train", "eval")
#: DTU's light conditions, indices ``0..6``.
DTU_NUM_LIGHTS = 7
#: A list of scan names, the path of a list file, or ``None`` for every scan found.
ScanSpec = Union[str, Path, Sequence[str], None]


class SampleSpec(NamedTuple):
    """One sample: the reference view, its source views (``V - 1``) and the DTU light of a scan."""

    scan: str
    ref_view: int
    src_views: Tuple[int, ...]
    light: int


def check_lights(lights: Sequence[int]) -> Tuple[int, ...]:
    """Validate DTU light indices (non-empty, integers in ``[0, 7)``) and return them as a tuple of ``int``.

    Example:
        >>> check_lights([3])
        (3,)
    """
    lights = tuple(lights)
    if not lights:
        raise ValueError("`lights` must name at least one DTU light index in [0, 7)")
    for light in lights:
        if isinstance(light, bool) or not isinstance(light, (int, np.integer)) or not 0 <= light < DTU_NUM_LIGHTS:
            raise ValueError(f"`lights`: light index {light!r} is out of range [0, {DTU_NUM_LIGHTS})")
    return tuple(int(light) for light in lights)


def _discover(root: Path, layout: str) -> List[str]:
    if layout == "dtu_train":
        found = [p.name[: -len("_train")] for p in (root / "Rectified").glob("*_train") if p.is_dir()]
    else:  # hidden folders are the writers' temporary scenes
        found = [p.name for p in root.iterdir() if not p.name.startswith(".") and (p / "pair.txt").is_file()]
    if not found:
        raise ValueError(f"no scans found under {root} for layout {layout!r}; pass `scans`")
    return sorted(check_name(name, f"scan folder under {root}") for name in found)


def _read_list_file(path: Path) -> List[str]:
    if not path.is_file():
        raise FileNotFoundError(f"scan list file {path} does not exist (pass a list of names for scans)")
    names: List[str] = []
    for number, text in read_text_lines(path):
        name = text.split("#", 1)[0].strip()
        if not name:
            continue
        check_name(name, "scan name", source=(path, number))
        if name in names:
            raise DataFormatError(path, f"scan {name!r} is listed twice", line=number)
        names.append(name)
    if not names:
        raise DataFormatError(path, "the scan list names no scans")
    return names


def resolve_scans(root: Path, layout: str, scans: ScanSpec) -> List[str]:
    """The scan names of ``scans``: a list of names, a list file, or ``None`` for every scan under ``root``.

    Every name must be a plain folder name (:func:`~mvsblocks.io.check_name`: no separators,
    ``..``, NUL or leading ``.``), listed once.

    Args:
        root: the dataset root.
        layout: ``"dtu_train"`` or ``"eval"``.
        scans: a list of scan names, or the path of a list file (UTF-8, one name per line; blank lines
            and ``#`` comments ignored). ``None`` finds every scan (``Rectified/*_train`` for DTU,
            non-hidden sub-folders with a ``pair.txt`` for eval), sorted.

    Raises:
        FileNotFoundError: a missing list file.
        DataFormatError: (a ``ValueError``) a malformed list file (bad or repeated names, no names,
            not UTF-8), naming the file and line.
        ValueError: no scans found, or a bad or repeated name in the list given.
    """
    if scans is None:
        return _discover(root, layout)
    if isinstance(scans, (str, Path)):
        return _read_list_file(Path(scans))
    names = [check_name(os.fspath(name) if isinstance(name, os.PathLike) else name) for name in scans]
    if not names:
        raise ValueError("`scans` is empty")
    if len(set(names)) != len(names):
        raise ValueError(f"`scans` lists a scan twice: {names}")
    return names


def list_samples(
    root: Path, layout: str, scans: Sequence[str], num_views: int, lights: Sequence[int]
) -> List[SampleSpec]:
    """Every (scan, reference view, light) sample, with the first ``num_views - 1`` sources of ``pair.txt``.

    Raises:
        FileNotFoundError: a missing ``pair.txt``.
        ValueError: a reference view with fewer than ``num_views - 1`` source views.
    """
    samples = []
    for scan in scans:
        pair_file = dtu_pair_file(root) if layout == "dtu_train" else eval_pair_file(root, scan)
        for entry in read_pair(pair_file):
            if len(entry.sources) < num_views - 1:
                raise ValueError(
                    f"{pair_file}: reference view {entry.ref_view} of scan {scan!r} has "
                    f"{len(entry.sources)} source views but num_views={num_views} needs "
                    f"{num_views - 1}; lower `num_views`"
                )
            src_views = tuple(entry.src_views[: num_views - 1])
            samples.extend(SampleSpec(scan, entry.ref_view, src_views, light) for light in lights)
    return samples


def _view_problem(files: ViewFiles, layout: str, is_reference: bool) -> Optional[str]:
    if not files.image.is_file():
        return f"no image {files.image}"
    if not files.cam.is_file():
        return f"no cam file {files.cam}"
    if is_reference and layout == "dtu_train" and files.depth is None:
        return f"no ground-truth depth map in {files.image.parent.parent.parent / 'Depths' / files.image.parent.name}"
    if is_reference and layout == "eval" and files.depth is None and files.cam.parent.with_name("depths").is_dir():
        return f"no ground-truth depth in {files.cam.parent.with_name('depths')}, which other views have"
    return None


def check_sample_files(root: Path, layout: str, samples: Sequence[SampleSpec]) -> None:
    """Check, before any item is read, that every view the samples use has its files and a valid cam.

    Each view needs its image and cam (parsed once); a reference view needs its ground-truth depth in
    the DTU layout, and in an eval scan that has a ``depths/`` folder.

    Raises:
        FileNotFoundError: a missing file, naming the scan, the view and the file.
        DataFormatError: (a ``ValueError``) a malformed cam file, naming the file and line.
    """
    checked, parsed = set(), set()
    for sample in samples:
        for position, view in enumerate((sample.ref_view, *sample.src_views)):
            key = (sample.scan, view, sample.light, position == 0)
            if key in checked:
                continue
            checked.add(key)
            files = sample_view_files(root, layout, sample, view)
            problem = _view_problem(files, layout, position == 0)
            if problem is not None:
                role = "reference view" if position == 0 else f"a source view of reference view {sample.ref_view}"
                raise FileNotFoundError(f"scan {sample.scan!r}: view {view} ({role} in pair.txt) has {problem}")
            if files.cam not in parsed:
                read_cam(files.cam)
                parsed.add(files.cam)


def sample_view_files(root: Path, layout: str, sample: SampleSpec, view: int) -> ViewFiles:
    """The files of ``view`` of ``sample``'s scan (and, for DTU, its light)."""
    if layout == "dtu_train":
        return dtu_view_files(root, sample.scan, view, sample.light)
    return eval_view_files(root, sample.scan, view)
