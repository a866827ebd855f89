"""A COLMAP model (TEXT or BINARY, with or without distortion) as an evaluation-layout scene.

The conversion is :func:`mvsblocks.io.import_colmap`'s (depth ranges from the sparse points,
MVSNet's view-selection score, COLMAP's +0.5 pixel centres). It reads TEXT models of undistorted
cameras, so a BINARY model, or one with distortion, is first written as a TEXT model into a work folder,
with its images undistorted by kornia (:mod:`mvsblocks.io.undistort`), cropped to the rectangle
that every undistorted pixel sees (no black border reaches the estimator) and stored as PNG.

:func:`colmap_scene` also returns, per view, what the sparse points say about its depths
(:class:`~mvsblocks.apps.reconstruct.depth_range.SparseEvidence`), from which the pipeline sets the range.
"""

from __future__ import annotations

import logging
from pathlib import Path, PurePosixPath
from typing import Dict, NamedTuple

import numpy as np

from mvsblocks.apps.reconstruct.depth_range import SparseEvidence, sparse_evidence
from mvsblocks.io import (
    ColmapModel,
    confined_path,
    import_colmap,
    read_image,
    write_image,
)
from mvsblocks.io.colmap_binary import read_sparse_model
from mvsblocks.io.colmap_write import write_colmap_text as write_text_model
from mvsblocks.io.undistort import (
    crop_camera,
    crop_keypoints,
    has_distortion,
    undistort_colmap_image,
    undistort_keypoints,
    valid_crop,
)

__all__ = ["SCENE_NAME", "ColmapScene", "colmap_scene", "convert_colmap", "sparse_evidences"]

logger = logging.getLogger(__name__)

#: The scan folder name the converted scene gets inside the work folder.
SCENE_NAME = "scene"


def _check_model(model: ColmapModel, sparse_dir: Path) -> None:
    suffix = ".txt" if (sparse_dir / "cameras.txt").is_file() else ".bin"
    if not model.images:
        raise ValueError(f"{sparse_dir / ('images' + suffix)} lists no images: the COLMAP model is empty")
    if not model.points3d:
        raise ValueError(
            f"{sparse_dir / ('points3D' + suffix)} holds no 3D points: the depth ranges come from the sparse points"
        )


class ColmapScene(NamedTuple):
    """A converted COLMAP model.

    Attributes:
        path: the evaluation-layout scene folder.
        evidence: per view id, :class:`~mvsblocks.apps.reconstruct.depth_range.SparseEvidence` of its sparse points.
    """

    path: Path
    evidence: Dict[int, SparseEvidence]


def sparse_evidences(model: ColmapModel) -> Dict[int, SparseEvidence]:
    """Per view (numbered in image-name order, as :func:`~mvsblocks.io.import_colmap` does) its evidence."""
    point_ids = np.array(sorted(model.points3d), dtype=np.int64)
    xyz_all = np.array([model.points3d[int(pid)].xyz for pid in point_ids], dtype=np.float64).reshape(-1, 3)
    out = {}
    for view, image in enumerate(sorted(model.images.values(), key=lambda im: im.name)):
        camera = model.cameras[image.camera_id]
        ids = np.asarray(image.point3d_ids, dtype=np.int64)
        column = np.searchsorted(point_ids, ids).clip(0, max(len(point_ids) - 1, 0))
        seen = np.flatnonzero(point_ids[column] == ids) if len(point_ids) else np.zeros(0, dtype=np.int64)
        xyz = xyz_all[column[seen]]
        E = image.extrinsic()
        depths = xyz @ E[2, :3] + E[2, 3]
        pixels = np.asarray(image.xys, dtype=np.float64).reshape(-1, 2)[seen]
        out[view] = sparse_evidence(depths, pixels, camera.width, camera.height, f"image {image.name!r}")
    return out


def _undistort(model: ColmapModel, sparse_dir: Path, image_dir: Path, work: Path) -> tuple[ColmapModel, Dict[str, str]]:
    """Undistort every image of a distorted camera into ``work/images`` (PNG, cropped to its valid pixels).

    Returns the PINHOLE model of the cropped images (keypoints moved with them) and, per new image name,
    the model's original one.
    """
    names: Dict[str, str] = {}
    images = {}
    crops = {camera_id: valid_crop(camera) for camera_id, camera in model.cameras.items()}
    for image_id, image in model.images.items():
        camera = model.cameras[image.camera_id]
        source = confined_path(image_dir, image.name, what=f"image {image.name!r}", source=(sparse_dir, None))
        if not source.is_file():
            raise FileNotFoundError(f"{source} does not exist (image {image.name!r} of the model in {sparse_dir})")
        name = str(PurePosixPath(image.name.replace("\\", "/")).with_suffix(".png"))
        if name in names:
            raise ValueError(f"images {names[name]!r} and {image.name!r} of {sparse_dir} differ only in their suffix")
        names[name] = image.name
        x0, y0, x1, y1 = crops[image.camera_id]
        write_image(work / "images" / name, undistort_colmap_image(read_image(source), camera)[y0:y1, x0:x1])
        moved = crop_keypoints(undistort_keypoints(image, camera), crops[image.camera_id])
        images[image_id] = moved._replace(name=name)
    for camera_id, crop in crops.items():
        if crop != (0, 0, model.cameras[camera_id].width, model.cameras[camera_id].height):
            logger.info("camera %d: undistorted images cropped to x %d-%d, y %d-%d (no black border)",
                        camera_id, crop.x0, crop.x1, crop.y0, crop.y1)  # fmt: skip
    cameras = {camera_id: crop_camera(camera, crops[camera_id]) for camera_id, camera in model.cameras.items()}
    return ColmapModel(cameras, images, model.points3d), names


def colmap_scene(sparse_dir: Path, image_dir: Path, work: Path, num_src: int, num_depth: int) -> Path:
    """The scene folder of :func:`convert_colmap` (without the sparse evidence)."""
    return convert_colmap(sparse_dir, image_dir, work, num_src, num_depth).path


def convert_colmap(sparse_dir: Path, image_dir: Path, work: Path, num_src: int, num_depth: int) -> ColmapScene:
    """Convert the COLMAP model in ``sparse_dir`` into the evaluation layout ``work/scene``.

    Args:
        sparse_dir: a folder with a TEXT or BINARY model.
        image_dir: the folder the model's image names are relative to.
        work: an empty work folder (receives the TEXT model and undistorted images when needed).
        num_src: source views kept per reference in ``pair.txt``.
        num_depth: ``depth_num`` of the cams.

    Returns:
        :class:`ColmapScene`: the scene folder (with ``image_names.txt`` mapping view ids to the model's
        image names) and the sparse evidence of each view.

    Raises:
        FileNotFoundError: a missing model file or image.
        DataFormatError: a malformed model.
        ValueError: an empty model, a model without points, or what :func:`import_colmap` refuses.
    """
    model = read_sparse_model(sparse_dir)
    _check_model(model, sparse_dir)
    distorted = [c.camera_id for c in model.cameras.values() if has_distortion(c)]
    text_dir, images = sparse_dir, image_dir
    original: Dict[str, str] = {}
    if distorted:
        logger.info("undistorting the images of cameras %s of %s", distorted, sparse_dir)
        model, original = _undistort(model, sparse_dir, image_dir, work)
        images = work / "images"
    if distorted or not (sparse_dir / "cameras.txt").is_file():
        text_dir = write_text_model(work / "sparse", model, overwrite=True)
    scene = import_colmap(text_dir, images, work, SCENE_NAME, num_src=num_src, num_depth=num_depth, model=model)
    if distorted:
        _restore_names(scene / "image_names.txt", original)
    return ColmapScene(scene, sparse_evidences(model))


def _restore_names(path: Path, original: Dict[str, str]) -> None:
    """``image_names.txt`` with the user's image names, not those of the undistorted copies."""
    rows = [line.split(" ", 1) for line in path.read_text(encoding="utf-8").splitlines() if line]
    path.write_text("".join(f"{view} {original.get(name, name)}\n" for view, name in rows), encoding="utf-8")
