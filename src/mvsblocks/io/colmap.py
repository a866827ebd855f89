"""Import a COLMAP sparse model (TEXT format) into the evaluation layout.

COLMAP writes binary models by default; convert with
``colmap model_converter --input_path sparse/0 --output_path sparse_txt --output_type TXT``.
Distorted camera models must be undistorted first with ``colmap image_undistorter`` (it writes
PINHOLE cameras and the matching undistorted images).

The importer (:func:`import_colmap`) sets each view's depth range from the sparse points it observes,
selects source views with MVSNet's score (:func:`view_selection_scores`) and writes the scene. The
model types live in :mod:`~mvsblocks.io.colmap_model` (which also states the pixel and pose
conventions) and the readers in :mod:`~mvsblocks.io.colmap_text`; both are re-exported here.
"""

from __future__ import annotations

import logging
import shutil
from pathlib import Path
from typing import Optional, Sequence, Tuple

import numpy as np

from mvsblocks.io._common import PathLike
from mvsblocks.io.cams import CamFile, write_cam
from mvsblocks.io.colmap_model import (
    ColmapCamera,
    ColmapImage,
    ColmapModel,
    ColmapPoint3D,
    colmap_intrinsics,
    qvec_to_rotmat,
)
from mvsblocks.io.colmap_text import read_cameras_text, read_colmap_model, read_images_text, read_points3d_text
from mvsblocks.io.images import read_image, read_image_size, write_image
from mvsblocks.io.layout import scan_writer
from mvsblocks.io.pair import ViewPair, write_pair
from mvsblocks.io.paths import check_name, confined_path
from mvsblocks.io.view_selection import view_selection_scores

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
    model: Optional[ColmapModel] = None,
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
        model: the model of ``sparse_dir`` when the caller has read it already (it is not read again);
            ``None`` reads it with :func:`~mvsblocks.io.colmap_text.read_colmap_model`.

    Returns:
        The scene folder.

    Every image name of ``images.txt`` must stay inside ``image_dir`` (no absolute path, ``..`` or
    symbolic link out of it). The scene is written under a temporary name and renamed into place when
    complete, so a failure (or ``overwrite=True`` failing midway) leaves any old scene intact.

    Raises:
        FileNotFoundError: a missing model file or image (naming the path).
        DataFormatError: (a ``ValueError``) malformed model files (see
            :mod:`~mvsblocks.io.colmap_text`), or an image name that leaves ``image_dir``.
        ValueError: unknown/distorted camera models, image sizes that do not match their camera, a
            bad ``scan`` name, or a view without sparse points in front of it.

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
    check_name(scan)
    if model is not None and not isinstance(model, ColmapModel):
        raise TypeError(f"`model` must be a ColmapModel or None, got {type(model).__name__}")
    model = read_colmap_model(sparse_dir) if model is None else model
    image_dir = Path(image_dir)
    if not image_dir.is_dir():
        raise FileNotFoundError(f"{image_dir} is not a folder of images")
    images = sorted(model.images.values(), key=lambda im: im.name)
    if not images:
        raise ValueError(f"{Path(sparse_dir) / 'images.txt'} lists no images")
    names_file = Path(sparse_dir) / "images.txt"
    sources = [confined_path(image_dir, im.name, what=f"image {im.name!r}", source=(names_file, None)) for im in images]
    cameras = [model.cameras[image.camera_id] for image in images]
    intrinsics = [colmap_intrinsics(c, ignore_distortion=ignore_distortion, pixel_offset=pixel_offset) for c in cameras]
    extrinsics = np.stack([image.extrinsic() for image in images])
    xyz, visibility = _visibility(model, images)
    centres = -np.einsum("vji,vj->vi", extrinsics[:, :3, :3], extrinsics[:, :3, 3])
    scores = view_selection_scores(centres, xyz, visibility, theta0, sigma_low, sigma_high)
    pairs = [_best_sources(scores, view, num_src, images[view].name) for view in range(len(images))]
    cams = []
    for view, image in enumerate(images):
        depths = xyz[visibility[view]] @ extrinsics[view][2, :3] + extrinsics[view][2, 3]
        d_min, d_max = _depth_range(depths, (lo_pct, hi_pct), margin, image.name)
        interval = (d_max - d_min) / (num_depth - 1)
        cams.append(CamFile(extrinsics[view], intrinsics[view], d_min, interval, num_depth, d_max))
        _check_image_size(sources[view], cameras[view])
    with scan_writer(out_root, scan, overwrite) as stage:
        write_pair(stage / "pair.txt", pairs)
        for view, cam in enumerate(cams):
            write_cam(stage / "cams" / f"{view:08d}_cam.txt", cam)
            _copy_image(sources[view], stage / "images" / f"{view:08d}")
        names = "".join(f"{v:08d} {im.name}\n" for v, im in enumerate(images))
        (stage / "image_names.txt").write_text(names, encoding="utf-8")
    logger.info("imported %d COLMAP images into %s/%s", len(images), out_root, scan)
    return Path(out_root) / scan


def _visibility(model: ColmapModel, images: Sequence[ColmapImage]) -> Tuple[np.ndarray, np.ndarray]:
    """The sparse points ``(P, 3)`` and which view observes which ``(V, P)``."""
    point_ids = sorted(model.points3d)
    column = {pid: i for i, pid in enumerate(point_ids)}
    xyz = np.array([model.points3d[pid].xyz for pid in point_ids]).reshape(-1, 3)
    visibility = np.zeros((len(images), len(point_ids)), dtype=bool)
    for view, image in enumerate(images):
        cols = [column[pid] for pid in image.point3d_ids.tolist() if pid in column]
        visibility[view, cols] = True
    return xyz, visibility


def _best_sources(scores: np.ndarray, view: int, num_src: int, name: str) -> ViewPair:
    order = [int(j) for j in np.argsort(-scores[view], kind="stable") if j != view and scores[view, j] > 0]
    if not order:
        logger.warning("image %r shares no sparse points with any other view", name)
    return ViewPair(view, [(j, float(scores[view, j])) for j in order[:num_src]])
