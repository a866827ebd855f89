"""The CasMVSNet folder layouts: path conventions and a writer for the evaluation layout.

Evaluation layout (cams at the image resolution; ``depths``/``masks`` are optional ground truth)::

    {root}/{scan}/images/{vid:08d}.jpg|png
    {root}/{scan}/cams/{vid:08d}_cam.txt
    {root}/{scan}/pair.txt
    {root}/{scan}/depths/{vid:08d}.pfm
    {root}/{scan}/masks/{vid:08d}.png

DTU training layout (cams describe 1/4-resolution images, ``vid`` is 0-based, ``light`` 0..6)::

    {root}/Cameras/train/{vid:08d}_cam.txt   (or {root}/Cameras/{vid:08d}_cam.txt)
    {root}/Cameras/pair.txt
    {root}/Rectified/{scan}_train/rect_{vid+1:03d}_{light}_r5000.png
    {root}/Depths/{scan}_train/depth_map_{vid:04d}.pfm
    {root}/Depths/{scan}_train/depth_visual_{vid:04d}.png   (optional mask)
"""

from __future__ import annotations

import logging
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from mvsblocks.io._common import PathLike, to_numpy
from mvsblocks.io.atomic import staged_dir
from mvsblocks.io.cams import CamFile, write_cam
from mvsblocks.io.images import write_image, write_mask
from mvsblocks.io.pair import write_pair
from mvsblocks.io.paths import check_name, confined_path
from mvsblocks.io.pfm import write_pfm
from mvsblocks.io.view_selection import camera_angle_pairs

__all__ = [
    "SCAN_ENTRIES",
    "ViewFiles",
    "camera_angle_pairs",
    "dtu_pair_file",
    "dtu_view_files",
    "eval_pair_file",
    "eval_view_files",
    "scan_writer",
    "write_eval_layout",
]

logger = logging.getLogger(__name__)

_IMAGE_SUFFIXES = (".jpg", ".png")
# What write_eval_layout (and the COLMAP importer) own inside a scan folder.
#: What write_eval_layout (and the COLMAP importer) own inside a scan folder; other entries are kept.
SCAN_ENTRIES = ("images", "cams", "depths", "masks", "pair.txt", "image_names.txt")


class ViewFiles(NamedTuple):
    """The files of one view; ``depth`` and ``mask`` are ``None`` when absent."""

    image: Path
    cam: Path
    depth: Optional[Path]
    mask: Optional[Path]


def _optional(path: Path) -> Optional[Path]:
    return path if path.is_file() else None


def _view_stem(view: int) -> str:
    if isinstance(view, bool) or int(view) != view or view < 0:
        raise ValueError(f"`view` must be a non-negative integer, got {view!r}")
    return f"{int(view):08d}"


def _find_image(candidates: Sequence[Path], what: str) -> Path:
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"no image for {what}: tried " + ", ".join(str(c) for c in candidates))


def eval_pair_file(root: PathLike, scan: str) -> Path:
    """``{root}/{scan}/pair.txt`` (``scan`` must be a plain name; the path must stay inside ``root``)."""
    return confined_path(root, check_name(scan), "pair.txt", what=f"pair file of scan {scan!r}")


def eval_view_files(root: PathLike, scan: str, view: int) -> ViewFiles:
    """The files of ``view`` in the evaluation layout (image ``.jpg`` preferred over ``.png``).

    Every path is confined to ``root`` (:func:`~mvsblocks.io.paths.confined_path`).

    Raises:
        FileNotFoundError: no image, naming the paths tried.
        ValueError: a scan name that is not a plain folder name, or a file that resolves (through a
            symbolic link) outside ``root``.

    Example:
        >>> eval_view_files("/data", "scan1", 3).cam.as_posix()  # doctest: +SKIP
        '/data/scan1/cams/00000003_cam.txt'
    """
    stem, what = _view_stem(view), f"view {view} of scan {scan!r}"
    check_name(scan)

    def inside(*parts: str) -> Path:
        return confined_path(root, scan, *parts, what=what)

    return ViewFiles(
        image=_find_image([inside("images", f"{stem}{suffix}") for suffix in _IMAGE_SUFFIXES], what),
        cam=inside("cams", f"{stem}_cam.txt"),
        depth=_optional(inside("depths", f"{stem}.pfm")),
        mask=_optional(inside("masks", f"{stem}.png")),
    )


def dtu_pair_file(root: PathLike) -> Path:
    """``{root}/Cameras/pair.txt`` (shared by all DTU scans)."""
    return confined_path(root, "Cameras", "pair.txt", what="DTU pair file")


def dtu_view_files(root: PathLike, scan: str, view: int, light: int) -> ViewFiles:
    """The files of 0-based ``view`` under lighting ``light`` in the DTU training layout.

    The camera is ``Cameras/train/{view:08d}_cam.txt`` if it exists, else ``Cameras/{view:08d}_cam.txt``.
    Every path is confined to ``root``, as in :func:`eval_view_files`.
    """
    stem, what = _view_stem(view), f"view {view} of DTU scan {scan!r}"
    check_name(scan)

    def inside(*parts: str) -> Path:
        return confined_path(root, *parts, what=what)

    cam = inside("Cameras", "train", f"{stem}_cam.txt")
    if not cam.is_file() and inside("Cameras", f"{stem}_cam.txt").is_file():
        cam = inside("Cameras", f"{stem}_cam.txt")
    depth_dir = f"{scan}_train"
    return ViewFiles(
        image=inside("Rectified", f"{scan}_train", f"rect_{int(view) + 1:03d}_{int(light)}_r5000.png"),
        cam=cam,
        depth=_optional(inside("Depths", depth_dir, f"depth_map_{int(view):04d}.pfm")),
        mask=_optional(inside("Depths", depth_dir, f"depth_visual_{int(view):04d}.png")),
    )


def scan_writer(root: PathLike, scan: str, overwrite: bool) -> AbstractContextManager:
    """A staging folder for the scene ``{root}/{scan}``, published atomically when the block ends.

    See :func:`~mvsblocks.io.atomic.staged_dir`.

    Only :data:`SCAN_ENTRIES` are replaced (with ``overwrite``); a failure while writing leaves the old
    scene as it was. ``scan`` must be a plain folder name and ``{root}/{scan}`` must stay in ``root``.

    Raises:
        ValueError: a bad scan name or a scan folder that resolves outside ``root``.
        FileExistsError: the scene exists and ``overwrite`` is False.
    """
    scan_dir = confined_path(root, check_name(scan), what="scan folder")
    return staged_dir(scan_dir, SCAN_ENTRIES, overwrite)


def _images_hwc(images: Any) -> np.ndarray:
    data = to_numpy(images)
    if data.ndim == 4 and data.shape[-1] == 3:
        return data
    if data.ndim == 4 and data.shape[1] == 3:
        return np.moveaxis(data, 1, -1)
    raise ValueError(f"`images` must have shape (V, H, W, 3) or (V, 3, H, W), got {data.shape}")


def _per_view(values: Any, name: str, num_views: int) -> np.ndarray:
    data = to_numpy(values).astype(np.float64)
    if data.ndim > 1 or (data.ndim == 1 and data.shape[0] != num_views):
        raise ValueError(f"`{name}` must have shape (V,) with V={num_views} (or be a scalar), got {data.shape}")
    return np.broadcast_to(data, (num_views,))


def _check_stack(array: Any, name: str, shape: Tuple[int, ...], pattern: str) -> np.ndarray:
    data = to_numpy(array)
    if data.shape != shape:
        raise ValueError(f"`{name}` must have shape {pattern}={shape}, got {data.shape}")
    return data


def _write_views(stage: Path, pairs, frames, image_ext: str, cams, depths, masks) -> None:
    write_pair(stage / "pair.txt", pairs)
    for view, cam in enumerate(cams):
        name = f"{view:08d}"
        write_image(stage / "images" / f"{name}{image_ext}", frames[view])
        write_cam(stage / "cams" / f"{name}_cam.txt", cam)
        if depths is not None:
            write_pfm(stage / "depths" / f"{name}.pfm", depths[view].astype(np.float32))
        if masks is not None:
            write_mask(stage / "masks" / f"{name}.png", masks[view] > 0.5)


def write_eval_layout(
    root: PathLike,
    scan: str,
    images: Any,
    intrinsics: Any,
    extrinsics: Any,
    depth_min: Any,
    depth_interval: Any,
    depth_num: int,
    pairs: Optional[Sequence[Tuple[int, Sequence[Tuple[int, float]]]]] = None,
    depths: Any = None,
    masks: Any = None,
    overwrite: bool = False,
    *,
    depth_max: Any = None,
    image_ext: str = ".png",
) -> Path:
    """Write a scene in the evaluation layout (see the module docstring), readable by :class:`MVSDataset`.

    Args:
        root: the dataset root; the scene goes to ``{root}/{scan}``.
        scan: the scene folder name.
        images: ``(V, H, W, 3)`` or ``(V, 3, H, W)`` float in ``[0, 1]`` (or uint8), numpy or torch.
        intrinsics: ``K (V, 3, 3)`` at the image resolution.
        extrinsics: world→camera ``(V, 4, 4)``.
        depth_min: ``(V,)`` or a scalar, the first depth hypothesis of each view.
        depth_interval: ``(V,)`` or a scalar, the hypothesis spacing.
        depth_num: the number of hypotheses written to every cam file.
        pairs: ``[(ref, [(src, score), ...]), ...]`` for every view; default :func:`camera_angle_pairs`
            at the middle of each view's depth range.
        depths: optional ground-truth depth ``(V, H, W)`` (0 = unknown), written as PFM.
        masks: optional ground-truth validity ``(V, H, W)`` (bool or {0, 1}), written as PNG.
        overwrite: replace an existing scene (its images/cams/depths/masks/pair.txt are removed first).
        depth_max: optional ``(V,)`` or scalar written as the fourth depth field.
        image_ext: ``".png"`` (lossless, default) or ``".jpg"``.

    Returns:
        The scene folder ``{root}/{scan}``.

    Raises:
        ValueError: inconsistent shapes (naming the argument).
        FileExistsError: the scene exists and ``overwrite`` is False.

    Example:
        >>> import tempfile
        >>> K = np.array([[50.0, 0, 31.5], [0, 50, 15.5], [0, 0, 1]])
        >>> E = np.stack([np.eye(4)] * 2); E[1, 0, 3] = -0.1
        >>> out = write_eval_layout(tempfile.mkdtemp(), "toy", np.zeros((2, 32, 64, 3)),
        ...                         np.stack([K, K]), E, 1.0, 0.01, 64)
        >>> sorted(p.name for p in out.iterdir())
        ['cams', 'images', 'pair.txt']
    """
    if image_ext not in _IMAGE_SUFFIXES:
        raise ValueError(f"`image_ext` must be one of {_IMAGE_SUFFIXES}, got {image_ext!r}")
    frames = _images_hwc(images)
    num_views, height, width = frames.shape[:3]
    K = _check_stack(intrinsics, "intrinsics", (num_views, 3, 3), "(V, 3, 3)").astype(np.float64)
    E = _check_stack(extrinsics, "extrinsics", (num_views, 4, 4), "(V, 4, 4)").astype(np.float64)
    d_min = _per_view(depth_min, "depth_min", num_views)
    d_int = _per_view(depth_interval, "depth_interval", num_views)
    d_max = None if depth_max is None else _per_view(depth_max, "depth_max", num_views)
    if isinstance(depth_num, bool) or int(depth_num) != depth_num or depth_num < 1:
        raise ValueError(f"`depth_num` must be a positive integer, got {depth_num!r}")
    if depths is not None:
        depths = _check_stack(depths, "depths", (num_views, height, width), "(V, H, W)")
    if masks is not None:
        masks = _check_stack(masks, "masks", (num_views, height, width), "(V, H, W)")
    maxima = [None] * num_views if d_max is None else [float(d) for d in d_max]
    cams = [CamFile(E[v], K[v], float(d_min[v]), float(d_int[v]), int(depth_num), maxima[v]) for v in range(num_views)]
    if pairs is None:
        middle = d_min + 0.5 * d_int * (int(depth_num) - 1) if d_max is None else 0.5 * (d_min + d_max)
        pairs = camera_angle_pairs(E, middle)
    elif len(pairs) != num_views:
        raise ValueError(f"`pairs` must have one entry per view (V={num_views}), got {len(pairs)}")

    with scan_writer(root, scan, overwrite) as stage:
        _write_views(stage, pairs, frames, image_ext, cams, depths, masks)
    scan_dir = Path(root) / scan
    logger.info("wrote %d views to %s", num_views, scan_dir)
    return scan_dir
