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
import shutil
from pathlib import Path
from typing import Any, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from mvsblocks.data.io._common import PathLike, to_numpy
from mvsblocks.data.io.cams import CamFile, write_cam
from mvsblocks.data.io.images import write_image, write_mask
from mvsblocks.data.io.pair import ViewPair, write_pair
from mvsblocks.data.io.pfm import write_pfm

__all__ = [
    "ViewFiles",
    "camera_angle_pairs",
    "dtu_pair_file",
    "dtu_view_files",
    "eval_pair_file",
    "eval_view_files",
    "prepare_scan_dir",
    "write_eval_layout",
]

logger = logging.getLogger(__name__)

_IMAGE_SUFFIXES = (".jpg", ".png")
# What write_eval_layout (and the COLMAP importer) own inside a scan folder.
_MANAGED = ("images", "cams", "depths", "masks", "pair.txt", "image_names.txt")


class ViewFiles(NamedTuple):
    """The files of one view; ``depth`` and ``mask`` are ``None`` when absent."""

    image: Path
    cam: Path
    depth: Optional[Path]
    mask: Optional[Path]


def _optional(path: Path) -> Optional[Path]:
    return path if path.is_file() else None


def _find_image(folder: Path, stem: str, what: str) -> Path:
    candidates = [folder / f"{stem}{suffix}" for suffix in _IMAGE_SUFFIXES]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"no image for {what}: tried " + ", ".join(str(c) for c in candidates))


def eval_pair_file(root: PathLike, scan: str) -> Path:
    """``{root}/{scan}/pair.txt``."""
    return Path(root) / scan / "pair.txt"


def eval_view_files(root: PathLike, scan: str, view: int) -> ViewFiles:
    """The files of ``view`` in the evaluation layout (image ``.jpg`` preferred over ``.png``).

    Raises:
        FileNotFoundError: no image, naming the paths tried.

    Example:
        >>> eval_view_files("/data", "scan1", 3).cam.as_posix()  # doctest: +SKIP
        '/data/scan1/cams/00000003_cam.txt'
    """
    scan_dir = Path(root) / scan
    return ViewFiles(
        image=_find_image(scan_dir / "images", f"{view:08d}", f"view {view} of scan {scan!r}"),
        cam=scan_dir / "cams" / f"{view:08d}_cam.txt",
        depth=_optional(scan_dir / "depths" / f"{view:08d}.pfm"),
        mask=_optional(scan_dir / "masks" / f"{view:08d}.png"),
    )


def dtu_pair_file(root: PathLike) -> Path:
    """``{root}/Cameras/pair.txt`` (shared by all DTU scans)."""
    return Path(root) / "Cameras" / "pair.txt"


def dtu_view_files(root: PathLike, scan: str, view: int, light: int) -> ViewFiles:
    """The files of 0-based ``view`` under lighting ``light`` in the DTU training layout.

    The camera is ``Cameras/train/{view:08d}_cam.txt`` if it exists, else ``Cameras/{view:08d}_cam.txt``.
    """
    root = Path(root)
    cam = root / "Cameras" / "train" / f"{view:08d}_cam.txt"
    if not cam.is_file() and (root / "Cameras" / f"{view:08d}_cam.txt").is_file():
        cam = root / "Cameras" / f"{view:08d}_cam.txt"
    depth_dir = root / "Depths" / f"{scan}_train"
    return ViewFiles(
        image=root / "Rectified" / f"{scan}_train" / f"rect_{view + 1:03d}_{light}_r5000.png",
        cam=cam,
        depth=_optional(depth_dir / f"depth_map_{view:04d}.pfm"),
        mask=_optional(depth_dir / f"depth_visual_{view:04d}.png"),
    )


def _camera_centres(extrinsics: np.ndarray) -> np.ndarray:
    """World-space camera centres ``(V, 3)`` of world→camera ``(V, 4, 4)``: ``C = -R^T t``."""
    rot = extrinsics[:, :3, :3]
    return -np.einsum("vji,vj->vi", rot, extrinsics[:, :3, 3])


def camera_angle_pairs(extrinsics: Any, scene_depth: Any) -> List[ViewPair]:
    """Default view selection: all other views, sorted by the angle between the camera centres.

    For reference ``r`` the angle is measured at the scene point ``X_r`` on ``r``'s optical axis at
    ``scene_depth[r]``: ``θ = ∠(C_r − X_r, C_s − X_r)``. Sources are sorted by increasing ``θ``
    (nearest viewpoint first) and scored ``cos θ``.

    Args:
        extrinsics: world→camera ``(V, 4, 4)``.
        scene_depth: ``(V,)`` (or a scalar) typical scene depth of each view, e.g. the middle of its range.

    Returns:
        One :class:`ViewPair` per view with the ``V − 1`` other views.

    Example:
        >>> E = np.stack([np.eye(4)] * 3); E[1, 0, 3] = -1.0; E[2, 0, 3] = -3.0
        >>> camera_angle_pairs(E, 10.0)[0].src_views
        [1, 2]
    """
    extrinsics = to_numpy(extrinsics).astype(np.float64)
    if extrinsics.ndim != 3 or extrinsics.shape[1:] != (4, 4):
        raise ValueError(f"`extrinsics` must have shape (V, 4, 4), got {extrinsics.shape}")
    num_views = extrinsics.shape[0]
    depth = np.broadcast_to(to_numpy(scene_depth).astype(np.float64), (num_views,))
    centres = _camera_centres(extrinsics)
    axes = extrinsics[:, 2, :3]  # the optical axis in world coordinates: the third row of R
    pairs = []
    for ref in range(num_views):
        point = centres[ref] + depth[ref] * axes[ref]
        rays = centres - point
        rays /= np.maximum(np.linalg.norm(rays, axis=1, keepdims=True), 1e-12)
        cosines = np.clip(rays @ rays[ref], -1.0, 1.0)
        order = [int(v) for v in np.argsort(-cosines, kind="stable") if v != ref]
        pairs.append(ViewPair(ref, [(v, float(cosines[v])) for v in order]))
    return pairs


def prepare_scan_dir(root: PathLike, scan: str, overwrite: bool) -> Path:
    """Create ``{root}/{scan}``; refuse (or, with ``overwrite``, remove) existing layout entries."""
    if not scan or Path(scan).name != scan:
        raise ValueError(f"`scan` must be a plain folder name, got {scan!r}")
    scan_dir = Path(root) / scan
    existing = [scan_dir / name for name in _MANAGED if (scan_dir / name).exists()]
    if existing and not overwrite:
        raise FileExistsError(f"{existing[0]} already exists; pass overwrite=True to replace the scan {scan!r}")
    for path in existing:
        logger.info("overwrite=True: removing %s", path)
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()
    scan_dir.mkdir(parents=True, exist_ok=True)
    return scan_dir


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
    if pairs is None:
        middle = d_min + 0.5 * d_int * (int(depth_num) - 1) if d_max is None else 0.5 * (d_min + d_max)
        pairs = camera_angle_pairs(E, middle)
    elif len(pairs) != num_views:
        raise ValueError(f"`pairs` must have one entry per view (V={num_views}), got {len(pairs)}")

    scan_dir = prepare_scan_dir(root, scan, overwrite)
    write_pair(scan_dir / "pair.txt", pairs)
    for view in range(num_views):
        name = f"{view:08d}"
        write_image(scan_dir / "images" / f"{name}{image_ext}", frames[view])
        cam = CamFile(
            E[view],
            K[view],
            float(d_min[view]),
            float(d_int[view]),
            int(depth_num),
            None if d_max is None else float(d_max[view]),
        )
        write_cam(scan_dir / "cams" / f"{name}_cam.txt", cam)
        if depths is not None:
            write_pfm(scan_dir / "depths" / f"{name}.pfm", depths[view].astype(np.float32))
        if masks is not None:
            write_mask(scan_dir / "masks" / f"{name}.png", masks[view] > 0.5)
    logger.info("wrote %d views to %s", num_views, scan_dir)
    return scan_dir
