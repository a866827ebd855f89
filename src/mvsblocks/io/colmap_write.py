"""Writing COLMAP TEXT sparse models, and building one from the library's cameras.

:func:`write_colmap_text` writes ``cameras.txt``, ``images.txt`` and ``points3D.txt`` in the format that
:func:`~mvsblocks.io.colmap_text.read_colmap_model` (and COLMAP itself) reads. Floats are written in
their shortest exact form, so reading the files back gives the model bit for bit. The files are staged
and read back before they replace anything, so a bad model never leaves a half-written folder.

:func:`colmap_model_from_cameras` turns ``K (V, 3, 3)`` and world→camera ``E (V, 4, 4)`` in the library's
conventions into PINHOLE cameras and posed images (the inverse of :func:`~.colmap_model.colmap_intrinsics`
and :meth:`~.colmap_model.ColmapImage.extrinsic`): the principal point gains the half-pixel offset, and
the rotation becomes a unit quaternion with ``qw >= 0`` (:func:`rotmat_to_qvec`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Dict, Iterable, Sequence

import numpy as np

from mvsblocks.io._common import PathLike
from mvsblocks.io.atomic import staged_dir
from mvsblocks.io.colmap_model import COLMAP_CAMERA_MODELS, ColmapCamera, ColmapImage, ColmapModel
from mvsblocks.io.colmap_text import read_colmap_model
from mvsblocks.io.paths import check_relative

__all__ = ["COLMAP_TEXT_FILES", "colmap_model_from_cameras", "rotmat_to_qvec", "write_colmap_text"]

#: The files of a TEXT model, in the order :func:`write_colmap_text` writes them.
COLMAP_TEXT_FILES = ("cameras.txt", "images.txt", "points3D.txt")


def rotmat_to_qvec(rotation: np.ndarray) -> np.ndarray:
    """The unit quaternion ``(qw, qx, qy, qz)``, ``qw >= 0``, of a rotation matrix (inverse of ``qvec_to_rotmat``).

    Args:
        rotation: ``(3, 3)`` orthonormal with determinant +1 (to 1e-6).

    Raises:
        ValueError: ``rotation`` is not a finite ``(3, 3)`` rotation.

    Example:
        >>> (np.round(rotmat_to_qvec([[0, -1, 0], [1, 0, 0], [0, 0, 1]]), 6) + 0.0).tolist()  # 90° about z
        [0.707107, 0.0, 0.0, 0.707107]
    """
    r = np.asarray(rotation, dtype=np.float64)
    if r.shape != (3, 3) or not np.isfinite(r).all():
        raise ValueError(f"`rotation` must be a finite (3, 3) matrix, got shape {r.shape}")
    if not (np.allclose(r @ r.T, np.eye(3), atol=1e-6) and abs(np.linalg.det(r) - 1.0) < 1e-6):
        raise ValueError("`rotation` must be orthonormal with determinant +1 (a rotation, not a reflection)")
    # the largest of 4 qw², 4 qx², 4 qy², 4 qz² gives the best-conditioned branch
    diag = np.array(
        [np.trace(r), r[0, 0] - r[1, 1] - r[2, 2], r[1, 1] - r[0, 0] - r[2, 2], r[2, 2] - r[0, 0] - r[1, 1]]
    )
    k = int(np.argmax(diag))
    s = 2.0 * math.sqrt(max(1.0 + diag[k], 1e-300))  # 4 · |q_k|
    if k == 0:
        q = [s / 4, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    elif k == 1:
        q = [(r[2, 1] - r[1, 2]) / s, s / 4, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
    elif k == 2:
        q = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, s / 4, (r[1, 2] + r[2, 1]) / s]
    else:
        q = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, s / 4]
    qvec = np.asarray(q) / np.linalg.norm(q)
    return -qvec if qvec[0] < 0 else qvec


def colmap_model_from_cameras(
    intrinsics: np.ndarray,
    extrinsics: np.ndarray,
    width: int,
    height: int,
    names: Sequence[str],
    *,
    pixel_offset: float = 0.5,
) -> ColmapModel:
    """A COLMAP model of posed pinhole views: one PINHOLE camera (id ``v + 1``) and one image per view.

    Args:
        intrinsics: ``(V, 3, 3)`` K in the library's pixel convention (top-left pixel centre at 0).
        extrinsics: ``(V, 4, 4)`` world→camera ``[R | t]``, OpenCV axes.
        width, height: the images' size in pixels.
        names: ``V`` image file names, relative to the image folder.
        pixel_offset: added to the principal point (COLMAP pixel centres are at +0.5).

    Returns:
        :class:`~.colmap_model.ColmapModel` without keypoints or 3D points; image ids are ``v + 1``.

    Example:
        >>> K = np.array([[[50.0, 0, 31.5], [0, 50.0, 23.5], [0, 0, 1]]])
        >>> model = colmap_model_from_cameras(K, np.eye(4)[None], 64, 48, ["a.png"])
        >>> model.cameras[1].params.tolist(), model.images[1].qvec.tolist()
        ([50.0, 50.0, 32.0, 24.0], [1.0, 0.0, 0.0, 0.0])
    """
    K, E = np.asarray(intrinsics, dtype=np.float64), np.asarray(extrinsics, dtype=np.float64)
    if K.ndim != 3 or K.shape[1:] != (3, 3):
        raise ValueError(f"`intrinsics` must be (V, 3, 3), got {K.shape}")
    if E.shape != (K.shape[0], 4, 4):
        raise ValueError(f"`extrinsics` must be (V, 4, 4) with V = {K.shape[0]} (from `intrinsics`), got {E.shape}")
    if len(names) != K.shape[0]:
        raise ValueError(f"`names` must hold one name per view ({K.shape[0]}), got {len(names)}")
    if not (np.isfinite(K).all() and np.isfinite(E).all()):
        raise ValueError("`intrinsics` and `extrinsics` must be finite")
    cameras, images = {}, {}
    for v in range(K.shape[0]):
        if K[v, 0, 1] != 0 or np.any(K[v, 2] != (0, 0, 1)):
            raise ValueError(f"`intrinsics`[{v}] must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew), got {K[v]}")
        params = np.array([K[v, 0, 0], K[v, 1, 1], K[v, 0, 2] + pixel_offset, K[v, 1, 2] + pixel_offset])
        cameras[v + 1] = ColmapCamera(v + 1, "PINHOLE", int(width), int(height), params)
        qvec = rotmat_to_qvec(E[v, :3, :3])
        images[v + 1] = ColmapImage(
            v + 1, qvec, E[v, :3, 3].copy(), v + 1, str(names[v]), np.zeros((0, 2)), np.zeros(0, np.int64)
        )
    model = ColmapModel(cameras, images, {})
    _check_model(model)
    return model


def _number(value: float) -> str:
    text = repr(float(value))  # the shortest string that reads back as the same double
    return text[:-2] if text.endswith(".0") and "e" not in text else text


def _numbers(values: Iterable[float]) -> str:
    return " ".join(_number(v) for v in values)


def _check_finite(values: np.ndarray, what: str) -> None:
    if not np.isfinite(np.asarray(values, dtype=np.float64)).all():
        raise ValueError(f"{what} must be finite, got {np.asarray(values).tolist()}")


def _check_cameras(cameras: Dict[int, ColmapCamera]) -> None:
    for key, camera in cameras.items():
        if key != camera.camera_id:
            raise ValueError(f"`model.cameras` key {key} holds camera_id {camera.camera_id}")
        if camera.model not in COLMAP_CAMERA_MODELS:
            raise ValueError(f"camera {key}: model must be one of {tuple(COLMAP_CAMERA_MODELS)}, got {camera.model!r}")
        expected = COLMAP_CAMERA_MODELS[camera.model][0]
        if np.asarray(camera.params).shape != (expected,):
            raise ValueError(f"camera {key} ({camera.model}): `params` must have {expected} values")
        _check_finite(camera.params, f"camera {key} params")
        if not (int(camera.width) >= 1 and int(camera.height) >= 1):
            raise ValueError(f"camera {key}: width and height must be >= 1, got {camera.width}×{camera.height}")


def _check_image(key: int, image: ColmapImage, model: ColmapModel) -> None:
    if key != image.image_id:
        raise ValueError(f"`model.images` key {key} holds image_id {image.image_id}")
    if image.camera_id not in model.cameras:
        raise ValueError(f"image {key}: camera_id {image.camera_id} is not in `model.cameras`")
    check_relative(image.name, "image name")
    if image.name != image.name.strip() or any(c in image.name for c in "\r\n"):
        raise ValueError(f"image {key}: the name must not start or end with spaces or hold line breaks: {image.name!r}")
    _check_finite(image.qvec, f"image {key} qvec")
    _check_finite(image.tvec, f"image {key} tvec")
    if np.asarray(image.qvec).shape != (4,) or not np.linalg.norm(image.qvec) > 1e-12:
        raise ValueError(f"image {key}: qvec must be a non-zero (4,) quaternion, got {np.asarray(image.qvec).tolist()}")
    xys, ids = np.asarray(image.xys), np.asarray(image.point3d_ids)
    if xys.ndim != 2 or xys.shape[1:] != (2,) or ids.shape != (xys.shape[0],):
        raise ValueError(f"image {key}: xys must be (N, 2) and point3d_ids (N,), got {xys.shape} and {ids.shape}")
    _check_finite(xys, f"image {key} xys")
    missing = [int(i) for i in ids if i != -1 and int(i) not in model.points3d]
    if missing:
        raise ValueError(f"image {key}: point3d_ids {missing[:5]} are not in `model.points3d` (use -1 for none)")


def _check_model(model: ColmapModel) -> None:
    if not isinstance(model, ColmapModel):
        raise TypeError(f"`model` must be a ColmapModel, got {type(model).__name__}")
    _check_cameras(model.cameras)
    names = [image.name for image in model.images.values()]
    if len(set(names)) != len(names):
        raise ValueError("`model.images` repeats an image name")
    for key, image in model.images.items():
        _check_image(key, image, model)
    for key, point in model.points3d.items():
        if key != point.point3d_id:
            raise ValueError(f"`model.points3d` key {key} holds point3d_id {point.point3d_id}")
        _check_finite(point.xyz, f"point {key} xyz")
        rgb = np.asarray(point.rgb)
        if rgb.shape != (3,) or np.any((rgb < 0) | (rgb > 255) | (rgb != np.round(rgb))):
            raise ValueError(f"point {key}: rgb must be three integers in [0, 255], got {rgb.tolist()}")
        if len(point.image_ids) != len(point.point2d_idxs):
            raise ValueError(f"point {key}: image_ids and point2d_idxs must have the same length")
        if any(int(i) not in model.images for i in point.image_ids):
            raise ValueError(f"point {key}: its track names an image that is not in `model.images`")


def _cameras_text(model: ColmapModel) -> str:
    lines = ["# Camera list with one line of data per camera:", "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]"]
    for key in sorted(model.cameras):
        c = model.cameras[key]
        lines.append(f"{key} {c.model} {int(c.width)} {int(c.height)} {_numbers(c.params)}")
    return "\n".join(lines) + "\n"


def _images_text(model: ColmapModel) -> str:
    lines = [
        "# Image list with two lines of data per image:",
        "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME",
        "#   POINTS2D[] as (X, Y, POINT3D_ID)",
    ]
    for key in sorted(model.images):
        im = model.images[key]
        lines.append(f"{key} {_numbers(im.qvec)} {_numbers(im.tvec)} {im.camera_id} {im.name}")
        points = zip(np.asarray(im.xys).reshape(-1, 2), np.asarray(im.point3d_ids).reshape(-1))
        lines.append(" ".join(f"{_numbers(xy)} {int(i)}" for xy, i in points))
    return "\n".join(lines) + "\n"


def _points_text(model: ColmapModel) -> str:
    lines = ["# 3D point list with one line of data per point:", "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[]"]
    for key in sorted(model.points3d):
        p = model.points3d[key]
        track = " ".join(f"{int(i)} {int(j)}" for i, j in zip(p.image_ids, p.point2d_idxs))
        rgb = " ".join(str(int(c)) for c in p.rgb)
        lines.append(f"{key} {_numbers(p.xyz)} {rgb} {_number(p.error)} {track}".rstrip())
    return "\n".join(lines) + "\n"


def write_colmap_text(sparse_dir: PathLike, model: ColmapModel, *, overwrite: bool = False) -> Path:
    """Write ``model`` as COLMAP's TEXT model (``cameras.txt``, ``images.txt``, ``points3D.txt``).

    Args:
        sparse_dir: the model folder (created if missing; other files in it are kept).
        model: the :class:`~.colmap_model.ColmapModel` to write.
        overwrite: replace existing model files; without it they raise before anything is written.

    Returns:
        ``sparse_dir`` as a :class:`~pathlib.Path`.

    Raises:
        FileExistsError: a model file exists and ``overwrite`` is False.
        ValueError: an inconsistent model (naming the camera, image or point).

    Example:
        >>> import tempfile
        >>> K = np.array([[[50.0, 0, 31.5], [0, 50.0, 23.5], [0, 0, 1]]])
        >>> model = colmap_model_from_cameras(K, np.eye(4)[None], 64, 48, ["a.png"])
        >>> folder = write_colmap_text(tempfile.mkdtemp() + "/sparse", model)
        >>> (folder / "cameras.txt").read_text().splitlines()[-1]
        '1 PINHOLE 64 48 50 50 32 24'
    """
    _check_model(model)
    with staged_dir(sparse_dir, COLMAP_TEXT_FILES, overwrite) as stage:
        for name, text in zip(COLMAP_TEXT_FILES, (_cameras_text(model), _images_text(model), _points_text(model))):
            (stage / name).write_text(text, encoding="utf-8")
        read_colmap_model(stage)  # what was written reads back, or nothing is published
    return Path(sparse_dir)
