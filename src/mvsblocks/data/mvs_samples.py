"""Which samples an MVS folder offers: its scans, and per scan the (reference, sources, light) tuples of ``pair.txt``.

Layouts (see :mod:`mvsblocks.data.io.layout` for the file names): ``"dtu_train"`` (one ``pair.txt`` for
all scans, every sample repeated per DTU light) and ``"eval"`` (one ``pair.txt`` per scan, light 0).
"""

from __future__ import annotations

from pathlib import Path
from typing import List, NamedTuple, Sequence, Tuple, Union

import numpy as np

from mvsblocks.data.io import ViewFiles, dtu_pair_file, dtu_view_files, eval_pair_file, eval_view_files, read_pair

__all__ = [
    "DTU_NUM_LIGHTS",
    "LAYOUTS",
    "SampleSpec",
    "ScanSpec",
    "check_lights",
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


def resolve_scans(root: Path, layout: str, scans: ScanSpec) -> List[str]:
    """The scan names of ``scans``: a list of names, a list file, or ``None`` for every scan under ``root``.

    Args:
        root: the dataset root.
        layout: ``"dtu_train"`` or ``"eval"``.
        scans: a list of scan names, or the path of a list file (one name per line; blank lines and
            ``#`` comments ignored). ``None`` finds every scan (``Rectified/*_train`` for DTU,
            sub-folders with a ``pair.txt`` for eval), sorted.

    Raises:
        FileNotFoundError: a missing list file.
        ValueError: no scans (found, listed or given).
    """
    if scans is None:
        if layout == "dtu_train":
            found = [p.name[: -len("_train")] for p in (root / "Rectified").glob("*_train") if p.is_dir()]
        else:
            found = [p.name for p in root.iterdir() if (p / "pair.txt").is_file()]
        if not found:
            raise ValueError(f"no scans found under {root} for layout {layout!r}; pass `scans`")
        return sorted(found)
    if isinstance(scans, (str, Path)):
        path = Path(scans)
        if not path.is_file():
            raise FileNotFoundError(f"scan list file {path} does not exist (pass a list of names for scans)")
        with open(path, encoding="utf-8") as handle:
            names = [line.split("#", 1)[0].strip() for line in handle]
        names = [name for name in names if name]
        if not names:
            raise ValueError(f"scan list file {path} names no scans")
        return names
    names = [str(name) for name in scans]
    if not names:
        raise ValueError("`scans` is empty")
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


def sample_view_files(root: Path, layout: str, sample: SampleSpec, view: int) -> ViewFiles:
    """The files of ``view`` of ``sample``'s scan (and, for DTU, its light)."""
    if layout == "dtu_train":
        return dtu_view_files(root, sample.scan, view, sample.light)
    return eval_view_files(root, sample.scan, view)
