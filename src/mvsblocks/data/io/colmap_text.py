"""Readers for COLMAP's TEXT sparse model: ``cameras.txt``, ``images.txt`` and ``points3D.txt``.

COLMAP writes binary models by default; convert with
``colmap model_converter --input_path sparse/0 --output_path sparse_txt --output_type TXT``.
The pixel and pose conventions of what is read are in :mod:`mvsblocks.data.io.colmap_model`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Sequence, Tuple

import numpy as np

from mvsblocks.data.io._common import PathLike, existing_file, text_lines
from mvsblocks.data.io.colmap_model import (
    COLMAP_CAMERA_MODELS,
    UNDISTORT_HINT,
    ColmapCamera,
    ColmapImage,
    ColmapModel,
    ColmapPoint3D,
    qvec_to_rotmat,
)

__all__ = ["read_cameras_text", "read_colmap_model", "read_images_text", "read_points3d_text"]


def _floats(tokens: Sequence[str], number: int, what: str, path: Path) -> np.ndarray:
    try:
        return np.array([float(t) for t in tokens], dtype=np.float64)
    except ValueError:
        raise ValueError(f"{path}: line {number}: expected numbers for {what}, got {' '.join(tokens)!r}") from None


def _integer(token: str, number: int, what: str, path: Path) -> int:
    try:
        return int(token)
    except ValueError:
        raise ValueError(f"{path}: line {number}: expected an integer {what}, got {token!r}") from None


def _data_lines(path: PathLike) -> List[Tuple[int, str]]:
    return [(n, text) for n, text in text_lines(path) if not text.startswith("#")]


def read_cameras_text(path: PathLike) -> Dict[int, ColmapCamera]:
    """Read COLMAP ``cameras.txt`` (models SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: an unsupported model or a malformed line, with the path and line number.
    """
    path = existing_file(path)
    cameras = {}
    for number, text in _data_lines(path):
        tokens = text.split()
        if len(tokens) < 4:
            raise ValueError(f"{path}: line {number}: expected 'CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]', got {text!r}")
        model = tokens[1].upper()
        if model not in COLMAP_CAMERA_MODELS:
            raise ValueError(
                f"{path}: line {number}: unsupported camera model {tokens[1]!r} "
                f"(supported: {', '.join(COLMAP_CAMERA_MODELS)}); {UNDISTORT_HINT}"
            )
        count = COLMAP_CAMERA_MODELS[model][0]
        if len(tokens) != 4 + count:
            raise ValueError(f"{path}: line {number}: model {model} takes {count} parameters, got {len(tokens) - 4}")
        camera = ColmapCamera(
            camera_id=_integer(tokens[0], number, "CAMERA_ID", path),
            model=model,
            width=_integer(tokens[2], number, "WIDTH", path),
            height=_integer(tokens[3], number, "HEIGHT", path),
            params=_floats(tokens[4:], number, f"the {model} parameters", path),
        )
        cameras[camera.camera_id] = camera
    return cameras


def read_images_text(path: PathLike) -> Dict[int, ColmapImage]:
    """Read COLMAP ``images.txt``: per image a pose line and a (possibly empty) 2D-points line.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: a malformed line, with the path and line number.
    """
    path = existing_file(path)
    with open(path, encoding="utf-8") as handle:
        raw = [(i + 1, line.strip()) for i, line in enumerate(handle) if not line.lstrip().startswith("#")]
    images = {}
    index = 0
    while index < len(raw):
        number, text = raw[index]
        index += 1
        if not text:
            continue
        tokens = text.split()
        if len(tokens) < 10:
            raise ValueError(
                f"{path}: line {number}: expected 'IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME', got {text!r}"
            )
        points_number, points_text = raw[index] if index < len(raw) else (number + 1, "")
        index += 1
        point_tokens = points_text.split()
        if len(point_tokens) % 3:
            raise ValueError(
                f"{path}: line {points_number}: expected 'X Y POINT3D_ID' triples, got {len(point_tokens)} values"
            )
        points = _floats(point_tokens, points_number, "the 2D points", path).reshape(-1, 3)
        image = ColmapImage(
            image_id=_integer(tokens[0], number, "IMAGE_ID", path),
            qvec=_floats(tokens[1:5], number, "the quaternion", path),
            tvec=_floats(tokens[5:8], number, "the translation", path),
            camera_id=_integer(tokens[8], number, "CAMERA_ID", path),
            name=" ".join(tokens[9:]),
            xys=points[:, :2],
            point3d_ids=points[:, 2].astype(np.int64),
        )
        qvec_to_rotmat(image.qvec)  # validates the quaternion
        images[image.image_id] = image
    return images


def read_points3d_text(path: PathLike) -> Dict[int, ColmapPoint3D]:
    """Read COLMAP ``points3D.txt``.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: a malformed line, with the path and line number.
    """
    path = existing_file(path)
    points = {}
    for number, text in _data_lines(path):
        tokens = text.split()
        if len(tokens) < 8 or (len(tokens) - 8) % 2:
            raise ValueError(
                f"{path}: line {number}: expected 'POINT3D_ID X Y Z R G B ERROR (IMAGE_ID POINT2D_IDX)*', got {text!r}"
            )
        track = np.array([_integer(t, number, "track entry", path) for t in tokens[8:]], dtype=np.int64)
        point = ColmapPoint3D(
            point3d_id=_integer(tokens[0], number, "POINT3D_ID", path),
            xyz=_floats(tokens[1:4], number, "XYZ", path),
            rgb=_floats(tokens[4:7], number, "RGB", path).astype(np.uint8),
            error=float(_floats(tokens[7:8], number, "ERROR", path)[0]),
            image_ids=track[0::2],
            point2d_idxs=track[1::2],
        )
        points[point.point3d_id] = point
    return points


def read_colmap_model(sparse_dir: PathLike) -> ColmapModel:
    """Read ``cameras.txt``, ``images.txt`` and ``points3D.txt`` from ``sparse_dir``.

    Raises:
        FileNotFoundError: a missing file (with a hint when only the binary ``.bin`` model exists).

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
    return ColmapModel(
        read_cameras_text(files["cameras"]),
        read_images_text(files["images"]),
        read_points3d_text(files["points3D"]),
    )
