"""Readers for COLMAP's TEXT sparse model: ``cameras.txt``, ``images.txt`` and ``points3D.txt``.

COLMAP writes binary models by default; convert with
``colmap model_converter --input_path sparse/0 --output_path sparse_txt --output_type TXT``.
The pixel and pose conventions of what is read are in :mod:`mvsblocks.io.colmap_model`.

Every field is checked; a malformed file raises :class:`~mvsblocks.io.errors.DataFormatError`
naming the file and line: ids that are not integers in ``[0, 2**32)`` (3D point ids up to ``2**63``)
or that repeat, image sizes outside ``[1, 2**20]``, focal lengths that are not positive or absurd, principal
points far off the image (:func:`~.colmap_model.camera_problem`; these name the camera too), poses,
coordinates or errors that are not finite, a zero quaternion, colours that are not integers in
``[0, 255]``, image names that would leave the image folder (absolute, ``..``, NUL), a repeated image
name, and (in :func:`read_colmap_model`) references to cameras, images or points the model lacks.
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Sequence, Tuple

import numpy as np

from mvsblocks.io._common import PathLike, existing_file
from mvsblocks.io.colmap_model import (
    COLMAP_CAMERA_MODELS,
    UNDISTORT_HINT,
    ColmapCamera,
    ColmapImage,
    ColmapModel,
    ColmapPoint3D,
    camera_problem,
)
from mvsblocks.io.errors import DataFormatError, parse_float, parse_int, read_text_lines
from mvsblocks.io.paths import check_relative

__all__ = ["read_cameras_text", "read_colmap_model", "read_images_text", "read_points3d_text"]

_ID_END = 2**32  # COLMAP's camera and image ids are uint32
_MAX_SIDE = 1 << 20


def _floats(tokens: Sequence[str], number: int, what: str, path: Path) -> np.ndarray:
    return np.array([parse_float(t, path, number, what) for t in tokens], dtype=np.float64)


def _ids(tokens: Sequence[str], number: int, what: str, path: Path, low: int = 0) -> np.ndarray:
    return np.array([parse_int(t, path, number, what, low=low) for t in tokens], dtype=np.int64)


def _data_lines(path: PathLike) -> List[Tuple[int, str]]:
    return [(n, text) for n, text in read_text_lines(path) if not text.startswith("#")]


def _unique(table: dict, key, number: int, what: str, path: Path) -> None:
    if key in table:
        raise DataFormatError(path, f"{what} {key!r} is listed twice", line=number)


def _camera_params(tokens: List[str], number: int, path: Path, camera: Tuple[int, str, int, int]) -> np.ndarray:
    """The finite parameters of ``camera = (id, model, width, height)``, checked by :func:`camera_problem`."""
    camera_id, model, width, height = camera
    try:
        params = _floats(tokens[4:], number, f"the {model} parameters", path)
    except DataFormatError as error:
        raise DataFormatError(path, f"{error.reason} (camera {camera_id})", line=number) from None
    problem = camera_problem(model, width, height, params)
    if problem is not None:
        raise DataFormatError(path, f"{problem} (camera {camera_id})", line=number)
    return params


def _camera(tokens: List[str], number: int, path: Path) -> ColmapCamera:
    model = tokens[1].upper()
    if model not in COLMAP_CAMERA_MODELS:
        message = f"unsupported camera model {tokens[1][:32]!r} (supported: {', '.join(COLMAP_CAMERA_MODELS)})"
        raise DataFormatError(path, f"{message}; {UNDISTORT_HINT}", line=number)
    count = COLMAP_CAMERA_MODELS[model][0]
    if len(tokens) != 4 + count:
        raise DataFormatError(path, f"model {model} takes {count} parameters, got {len(tokens) - 4}", line=number)
    camera_id = parse_int(tokens[0], path, number, "CAMERA_ID", low=0, high=_ID_END)
    width = parse_int(tokens[2], path, number, "WIDTH", low=1, high=_MAX_SIDE + 1)
    height = parse_int(tokens[3], path, number, "HEIGHT", low=1, high=_MAX_SIDE + 1)
    params = _camera_params(tokens, number, path, (camera_id, model, width, height))
    return ColmapCamera(camera_id=camera_id, model=model, width=width, height=height, params=params)


def read_cameras_text(path: PathLike) -> Dict[int, ColmapCamera]:
    """Read COLMAP ``cameras.txt`` (models SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        DataFormatError: (a ``ValueError``) an unsupported model or a malformed line (see the module
            docstring), with the path and line number.
    """
    path = existing_file(path)
    cameras: Dict[int, ColmapCamera] = {}
    for number, text in _data_lines(path):
        tokens = text.split()
        if len(tokens) < 4:
            message = f"expected 'CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]', got {text[:80]!r}"
            raise DataFormatError(path, message, line=number)
        camera = _camera(tokens, number, path)
        _unique(cameras, camera.camera_id, number, "CAMERA_ID", path)
        cameras[camera.camera_id] = camera
    return cameras


def _image(text: str, points: Tuple[int, str], number: int, path: Path) -> ColmapImage:
    tokens = text.split(maxsplit=9)
    if len(tokens) < 10:
        message = f"expected 'IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME', got {text[:80]!r}"
        raise DataFormatError(path, message, line=number)
    points_number, points_text = points
    point_tokens = points_text.split()
    if len(point_tokens) % 3:
        message = f"expected 'X Y POINT3D_ID' triples, got {len(point_tokens)} values"
        raise DataFormatError(path, message, line=points_number)
    qvec = _floats(tokens[1:5], number, "the quaternion", path)
    if not np.linalg.norm(qvec) > 1e-12:
        raise DataFormatError(path, f"the quaternion must be non-zero, got {qvec.tolist()}", line=number)
    return ColmapImage(
        image_id=parse_int(tokens[0], path, number, "IMAGE_ID", low=0, high=_ID_END),
        qvec=qvec,
        tvec=_floats(tokens[5:8], number, "the translation", path),
        camera_id=parse_int(tokens[8], path, number, "CAMERA_ID", low=0, high=_ID_END),
        name=check_relative(tokens[9], "image NAME", source=(path, number)),
        xys=_floats([t for i, t in enumerate(point_tokens) if i % 3 != 2], points_number, "X Y", path).reshape(-1, 2),
        point3d_ids=_ids(point_tokens[2::3], points_number, "POINT3D_ID", path, low=-1),
    )


def read_images_text(path: PathLike) -> Dict[int, ColmapImage]:
    """Read COLMAP ``images.txt``: per image a pose line and a (possibly empty) 2D-points line.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        DataFormatError: (a ``ValueError``) a malformed line (see the module docstring), with the
            path and line number.
    """
    path = existing_file(path)
    raw = [(n, text) for n, text in read_text_lines(path, keep_blank=True) if not text.startswith("#")]
    images: Dict[int, ColmapImage] = {}
    names: Dict[str, int] = {}
    index = 0
    while index < len(raw):
        number, text = raw[index]
        index += 1
        if not text:
            continue
        points = raw[index] if index < len(raw) else (number + 1, "")
        index += 1
        image = _image(text, points, number, path)
        _unique(images, image.image_id, number, "IMAGE_ID", path)
        _unique(names, image.name, number, "image NAME", path)
        images[image.image_id] = image
        names[image.name] = image.image_id
    return images


def _point(tokens: List[str], number: int, path: Path) -> ColmapPoint3D:
    track = _ids(tokens[8:], number, "track entry (IMAGE_ID POINT2D_IDX)", path)
    return ColmapPoint3D(
        point3d_id=parse_int(tokens[0], path, number, "POINT3D_ID", low=0),
        xyz=_floats(tokens[1:4], number, "XYZ", path),
        rgb=np.array([parse_int(t, path, number, "colour R G B", low=0, high=256) for t in tokens[4:7]], np.uint8),
        error=parse_float(tokens[7], path, number, "ERROR"),
        image_ids=track[0::2],
        point2d_idxs=track[1::2],
    )


def read_points3d_text(path: PathLike) -> Dict[int, ColmapPoint3D]:
    """Read COLMAP ``points3D.txt``.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        DataFormatError: (a ``ValueError``) a malformed line (see the module docstring), with the
            path and line number.
    """
    path = existing_file(path)
    points: Dict[int, ColmapPoint3D] = {}
    for number, text in _data_lines(path):
        tokens = text.split()
        if len(tokens) < 8 or (len(tokens) - 8) % 2:
            message = f"expected 'POINT3D_ID X Y Z R G B ERROR (IMAGE_ID POINT2D_IDX)*', got {text[:80]!r}"
            raise DataFormatError(path, message, line=number)
        point = _point(tokens, number, path)
        _unique(points, point.point3d_id, number, "POINT3D_ID", path)
        points[point.point3d_id] = point
    return points


def _check_references(model: ColmapModel, files: Dict[str, Path]) -> None:
    """Every camera, image and point a model file refers to exists in the model."""
    for image in model.images.values():
        if image.camera_id not in model.cameras:
            message = f"image {image.name!r} uses camera {image.camera_id}, which cameras.txt does not define"
            raise DataFormatError(files["images"], message)
        missing = set(image.point3d_ids[image.point3d_ids >= 0].tolist()) - model.points3d.keys()
        if missing:
            message = f"image {image.name!r} observes POINT3D_ID {min(missing)}, which points3D.txt does not define"
            raise DataFormatError(files["images"], message)
    for point in model.points3d.values():
        missing = set(point.image_ids.tolist()) - model.images.keys()
        if missing:
            message = f"point {point.point3d_id} is seen by IMAGE_ID {min(missing)}, which images.txt does not define"
            raise DataFormatError(files["points3D"], message)


def read_colmap_model(sparse_dir: PathLike) -> ColmapModel:
    """Read ``cameras.txt``, ``images.txt`` and ``points3D.txt`` from ``sparse_dir``.

    Raises:
        FileNotFoundError: a missing file (with a hint when only the binary ``.bin`` model exists).
        DataFormatError: (a ``ValueError``) a malformed file, or a reference to a camera, image or
            point that the model does not define.

    Example:
        >>> model = read_colmap_model("dense/sparse_txt")  # doctest: +SKIP
    """
    sparse_dir = Path(sparse_dir)
    files = {}
    for name in ("cameras", "images", "points3D"):
        path = sparse_dir / f"{name}.txt"
        if not path.is_file():
            hint = ""
            if (sparse_dir / f"{name}.bin").is_file():
                hint = " (only the binary model exists: run `colmap model_converter --output_type TXT`)"
            raise FileNotFoundError(f"{path} does not exist{hint}")
        files[name] = path
    model = ColmapModel(
        read_cameras_text(files["cameras"]),
        read_images_text(files["images"]),
        read_points3d_text(files["points3D"]),
    )
    _check_references(model, files)
    return model
