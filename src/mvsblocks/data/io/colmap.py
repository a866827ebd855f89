"""Import a COLMAP sparse model (TEXT format) into the evaluation layout.

COLMAP writes binary models by default; convert with
``colmap model_converter --input_path sparse/0 --output_path sparse_txt --output_type TXT``.
Distorted camera models must be undistorted first with ``colmap image_undistorter`` (it writes
PINHOLE cameras and the matching undistorted images).

The importer (:func:`import_colmap`) sets each view's depth range from the sparse points it observes,
selects source views with MVSNet's score (:func:`view_selection_scores`) and writes the scene. The
model types live in :mod:`~mvsblocks.data.io.colmap_model` (which also states the pixel and pose
conventions) and the readers in :mod:`~mvsblocks.data.io.colmap_text`; both are re-exported here.
"""

from __future__ import annotations

import logging
import shutil
from pathlib import Path
from typing import Tuple

import numpy as np

from mvsblocks.data.io._common import PathLike
from mvsblocks.data.io.cams import CamFile, write_cam
from mvsblocks.data.io.colmap_model import (
    ColmapCamera,
    ColmapImage,
    ColmapModel,
    ColmapPoint3D,
    colmap_intrinsics,
    qvec_to_rotmat,
)
from mvsblocks.data.io.colmap_text import read_cameras_text, read_colmap_model, read_images_text, read_points3d_text
from mvsblocks.data.io.images import read_image, read_image_size, write_image
from mvsblocks.data.io.layout import prepare_scan_dir
from mvsblocks.data.io.pair import ViewPair, write_pair

__all__ = [
    "ColmapCamera",
    "ColmapImage",
    "ColmapModel",
    "ColmapPoint3D",
    "colmap_intrinsics",
    "import_colmap",
    "qvec_to_rotmat",
    "read_cameras_text",
    "read_colmap_model",
    "read_images_text",
    "read_points3d_text",
    "view_selection_scores",
]

logger = logging.getLogger(__name__)


def _gaussian_weight(theta: np.ndarray, theta0: float, sigma_low: float, sigma_high: float) -> np.ndarray:
    sigma = np.where(theta <= theta0, sigma_low, sigma_high)
    return np.exp(-((theta - theta0) ** 2) / (2.0 * sigma**2))


def view_selection_scores(
    centres: np.ndarray,
    points: np.ndarray,
    visibility: np.ndarray,
    theta0: float = 5.0,
    sigma_low: float = 1.0,
    sigma_high: float = 10.0,
    chunk: int = 4096,
) -> np.ndarray:
    """MVSNet's pairwise view-selection score from shared sparse points.

    ``score(i, j) = Σ_p G(θ_ij(p))`` over the points ``p`` seen by both views, where ``θ_ij(p)`` is the
    angle (degrees) between the rays from ``p`` to the two camera centres and
    ``G(θ) = exp(−(θ − θ0)² / (2σ²))`` with ``σ = sigma_low`` for ``θ ≤ θ0`` and ``sigma_high`` above.

    Args:
        centres: camera centres ``(V, 3)``.
        points: sparse points ``(P, 3)``.
        visibility: ``(V, P)`` bool, whether view ``v`` observes point ``p``.
        theta0, sigma_low, sigma_high: the Gaussian's peak and widths in degrees.
        chunk: points processed at once (bounds the memory to ``chunk × V``).

    Returns:
        ``(V, V)`` float64, symmetric, zero on the diagonal.

    Example:
        >>> C = np.array([[0.0, 0, 0], [np.tan(np.radians(5.0)), 0, 0]])
        >>> round(float(view_selection_scores(C, np.array([[0.0, 0, 1]]), np.ones((2, 1), bool))[0, 1]), 4)
        1.0
    """
    centres = np.asarray(centres, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    visibility = np.asarray(visibility, dtype=bool)
    num_views = centres.shape[0]
    if visibility.shape != (num_views, points.shape[0]):
        raise ValueError(f"`visibility` must have shape (V, P)={(num_views, points.shape[0])}, got {visibility.shape}")
    scores = np.zeros((num_views, num_views))
    for ref in range(num_views):
        seen = np.flatnonzero(visibility[ref])
        for start in range(0, seen.size, chunk):
            index = seen[start : start + chunk]
            rays = centres[None, :, :] - points[index, None, :]  # (n, V, 3)
            rays /= np.maximum(np.linalg.norm(rays, axis=-1, keepdims=True), 1e-12)
            cosines = np.einsum("nvc,nc->nv", rays, rays[:, ref])
            theta = np.degrees(np.arccos(np.clip(cosines, -1.0, 1.0)))
            weight = _gaussian_weight(theta, theta0, sigma_low, sigma_high) * visibility[:, index].T
            scores[ref] += weight.sum(axis=0)
        scores[ref, ref] = 0.0
    return scores


def _depth_range(depths: np.ndarray, percentiles: Tuple[float, float], margin: float, name: str) -> Tuple[float, float]:
    """Robust ``[lo, hi]`` of the positive ``depths``, widened by ``margin × (hi − lo)`` on each side."""
    depths = depths[depths > 0]
    if depths.size == 0:
        raise ValueError(f"image {name!r}: no sparse point lies in front of the camera; cannot set a depth range")
    lo, hi = np.percentile(depths, percentiles)
    width = max(hi - lo, 1e-2 * hi)
    return max(lo - margin * width, 0.5 * lo), hi + margin * width


def _check_image_size(source: Path, camera: ColmapCamera) -> None:
    height, width = read_image_size(source)
    if (width, height) != (camera.width, camera.height):
        raise ValueError(
            f"{source} is {width}x{height} but camera {camera.camera_id} is "
            f"{camera.width}x{camera.height}; use the images that belong to this model "
            "(e.g. the undistorted images written by `colmap image_undistorter`)"
        )


def _copy_image(source: Path, target_stem: Path) -> None:
    target_stem.parent.mkdir(parents=True, exist_ok=True)
    suffix = source.suffix.lower()
    if suffix in (".jpg", ".jpeg", ".png"):
        shutil.copyfile(source, target_stem.with_suffix(".png" if suffix == ".png" else ".jpg"))
    else:
        write_image(target_stem.with_suffix(".png"), read_image(source))


def import_colmap(
    sparse_dir: PathLike,
    image_dir: PathLike,
    out_root: PathLike,
    scan: str = "scan1",
    num_src: int = 10,
    depth_percentiles: Tuple[float, float] = (1.0, 99.0),
    margin: float = 0.1,
    num_depth: int = 192,
    overwrite: bool = False,
    *,
    ignore_distortion: bool = False,
    pixel_offset: float = 0.5,
    theta0: float = 5.0,
    sigma_low: float = 1.0,
    sigma_high: float = 10.0,
) -> Path:
    """Convert a COLMAP TEXT model and its images into the evaluation layout ``{out_root}/{scan}``.

    Views are numbered ``0..V−1`` in the order of the image names; ``image_names.txt`` records the
    original name of each view. Per view:

    - cam: the COLMAP pose and intrinsics (:func:`colmap_intrinsics`) at the image resolution; the
      depth range is the ``depth_percentiles`` of the camera-z of the sparse points the view
      observes, widened by ``margin × (hi − lo)`` on each side (never below half the low percentile),
      written as ``depth_min interval num_depth depth_max`` with
      ``interval = (depth_max − depth_min) / (num_depth − 1)``;
    - pair: the ``num_src`` views with the highest :func:`view_selection_scores` (only views sharing
      points);
    - image: JPEG/PNG files are copied byte for byte, other formats converted to PNG.

    Args:
        sparse_dir: folder with ``cameras.txt``, ``images.txt`` and ``points3D.txt``.
        image_dir: folder the image names in ``images.txt`` are relative to.
        out_root: the dataset root to write into.
        scan: the scene folder name.
        num_src: source views per reference.
        depth_percentiles: the robust low/high percentiles of the sparse depths.
        margin: the range widening, as a fraction of ``hi − lo``.
        num_depth: ``depth_num`` written to the cams.
        overwrite: replace an existing scene.
        ignore_distortion: see :func:`colmap_intrinsics`.
        pixel_offset: see :func:`colmap_intrinsics`.
        theta0, sigma_low, sigma_high: see :func:`view_selection_scores`.

    Returns:
        The scene folder.

    Raises:
        FileNotFoundError: a missing model file or image (naming the path).
        ValueError: malformed model files, unknown/distorted camera models, image sizes that do not
            match their camera, or a view without sparse points in front of it.

    Example:
        >>> import_colmap("dense/sparse_txt", "dense/images", "mvs_data", scan="garden")  # doctest: +SKIP
    """
    if isinstance(num_depth, bool) or not isinstance(num_depth, int) or num_depth < 2:
        raise ValueError(f"`num_depth` must be an integer >= 2, got {num_depth!r}")
    if isinstance(num_src, bool) or not isinstance(num_src, int) or num_src < 0:
        raise ValueError(f"`num_src` must be an integer >= 0, got {num_src!r}")
    lo_pct, hi_pct = depth_percentiles
    if not 0 <= lo_pct <= hi_pct <= 100:
        raise ValueError(f"`depth_percentiles` must satisfy 0 <= low <= high <= 100, got {depth_percentiles!r}")
    if margin < 0:
        raise ValueError(f"`margin` must be >= 0, got {margin!r}")
    model = read_colmap_model(sparse_dir)
    image_dir = Path(image_dir)
    if not image_dir.is_dir():
        raise FileNotFoundError(f"{image_dir} is not a folder of images")
    images = sorted(model.images.values(), key=lambda im: im.name)
    if not images:
        raise ValueError(f"{Path(sparse_dir) / 'images.txt'} lists no images")
    cameras, intrinsics, extrinsics = [], [], []
    for image in images:
        if image.camera_id not in model.cameras:
            raise ValueError(f"image {image.name!r} uses camera {image.camera_id}, which cameras.txt does not define")
        cameras.append(model.cameras[image.camera_id])
        intrinsics.append(
            colmap_intrinsics(cameras[-1], ignore_distortion=ignore_distortion, pixel_offset=pixel_offset)
        )
        extrinsics.append(image.extrinsic())
    point_ids = sorted(model.points3d)
    column = {pid: i for i, pid in enumerate(point_ids)}
    xyz = np.array([model.points3d[pid].xyz for pid in point_ids]).reshape(-1, 3)
    visibility = np.zeros((len(images), len(point_ids)), dtype=bool)
    for view, image in enumerate(images):
        cols = [column[pid] for pid in image.point3d_ids.tolist() if pid in column]
        visibility[view, cols] = True

    extrinsics_arr = np.stack(extrinsics)
    centres = -np.einsum("vji,vj->vi", extrinsics_arr[:, :3, :3], extrinsics_arr[:, :3, 3])
    scores = view_selection_scores(centres, xyz, visibility, theta0, sigma_low, sigma_high)
    pairs = []
    for view in range(len(images)):
        order = [int(j) for j in np.argsort(-scores[view], kind="stable") if j != view and scores[view, j] > 0]
        if not order:
            logger.warning("image %r shares no sparse points with any other view", images[view].name)
        pairs.append(ViewPair(view, [(j, float(scores[view, j])) for j in order[:num_src]]))

    cams = []
    for view, image in enumerate(images):
        depths = xyz[visibility[view]] @ extrinsics[view][2, :3] + extrinsics[view][2, 3]
        d_min, d_max = _depth_range(depths, (lo_pct, hi_pct), margin, image.name)
        interval = (d_max - d_min) / (num_depth - 1)
        cams.append(CamFile(extrinsics[view], intrinsics[view], d_min, interval, num_depth, d_max))
        _check_image_size(image_dir / image.name, cameras[view])

    scan_dir = prepare_scan_dir(out_root, scan, overwrite)
    write_pair(scan_dir / "pair.txt", pairs)
    for view, image in enumerate(images):
        write_cam(scan_dir / "cams" / f"{view:08d}_cam.txt", cams[view])
        _copy_image(image_dir / image.name, scan_dir / "images" / f"{view:08d}")
    (scan_dir / "image_names.txt").write_text(
        "".join(f"{v:08d} {im.name}\n" for v, im in enumerate(images)), encoding="utf-8"
    )
    logger.info("imported %d COLMAP images into %s", len(images), scan_dir)
    return scan_dir
