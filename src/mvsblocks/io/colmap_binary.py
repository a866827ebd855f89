"""Readers for COLMAP's BINARY sparse model (``cameras.bin``, ``images.bin``, ``points3D.bin``).

The layout is COLMAP's documented one (``src/colmap/scene/reconstruction_io.cc``), little endian:

- ``cameras.bin``: ``uint64 count``, then per camera ``uint32 camera_id, int32 model_id,
  uint64 width, uint64 height, float64 params[n(model)]``;
- ``images.bin``: ``uint64 count``, then per image ``uint32 image_id, float64 qw qx qy qz,
  float64 tx ty tz, uint32 camera_id, name (bytes up to a NUL), uint64 num_points2D``, then per point
  ``float64 x, float64 y, uint64 point3D_id`` (``2**64 − 1``, read as ``−1``, for none);
- ``points3D.bin``: ``uint64 count``, then per point ``uint64 point3D_id, float64 x y z,
  uint8 r g b, float64 error, uint64 track_length``, then per track entry ``uint32 image_id,
  uint32 point2D_idx``.

The values are checked as strictly as the TEXT reader checks them (:mod:`.colmap_text`; a camera's focal
lengths and principal point by :func:`~.colmap_model.camera_problem`, naming the camera); a malformed
or truncated file raises :class:`~mvsblocks.io.errors.DataFormatError` naming the file and the
byte offset. :func:`read_sparse_model` reads whichever model a folder holds.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path
from typing import Dict, Tuple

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
    text_name_problem,
)
from mvsblocks.io.colmap_text import read_colmap_model
from mvsblocks.io.errors import DataFormatError
from mvsblocks.io.paths import check_relative

__all__ = [
    "COLMAP_MODEL_IDS",
    "read_cameras_binary",
    "read_colmap_model_binary",
    "read_images_binary",
    "read_points3d_binary",
    "read_sparse_model",
]

#: COLMAP's camera model ids (``CameraModelId``); only those in ``COLMAP_CAMERA_MODELS`` are supported.
COLMAP_MODEL_IDS = {
    0: "SIMPLE_PINHOLE",
    1: "PINHOLE",
    2: "SIMPLE_RADIAL",
    3: "RADIAL",
    4: "OPENCV",
    5: "OPENCV_FISHEYE",
    6: "FULL_OPENCV",
    7: "FOV",
    8: "SIMPLE_RADIAL_FISHEYE",
    9: "RADIAL_FISHEYE",
    10: "THIN_PRISM_FISHEYE",
    11: "RAD_TAN_THIN_PRISM_FISHEYE",
}
_MAX_SIDE = 1 << 20
_NO_POINT = 2**64 - 1


class _Reader:
    """Sequential little-endian reads with the file and byte offset in every error."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.data = path.read_bytes()
        self.offset = 0

    def fail(self, message: str) -> None:
        raise DataFormatError(self.path, f"byte {self.offset}: {message}")

    def take(self, fmt: str, what: str) -> Tuple:
        size = struct.calcsize("<" + fmt)
        if self.offset + size > len(self.data):
            self.fail(f"file ended early, expected {what} ({size} bytes)")
        values = struct.unpack_from("<" + fmt, self.data, self.offset)
        self.offset += size
        return values

    def array(self, dtype: str, count: int, what: str) -> np.ndarray:
        size = np.dtype(dtype).itemsize * count
        if self.offset + size > len(self.data):
            self.fail(f"file ended early, expected {count} {what} ({size} bytes)")
        values = np.frombuffer(self.data, dtype=dtype, count=count, offset=self.offset)
        self.offset += size
        return values

    def count(self, what: str, min_size: int) -> int:
        (number,) = self.take("Q", f"the number of {what}")
        if number * min_size > len(self.data) - self.offset:
            self.fail(f"{number} {what} cannot fit in the {len(self.data)} bytes of the file")
        return number

    def finite(self, values, what: str) -> np.ndarray:
        values = np.asarray(values, dtype=np.float64)
        if not np.all(np.isfinite(values)):
            self.fail(f"{what} must be finite, got {values.tolist()}")
        return values

    def end(self) -> None:
        if self.offset != len(self.data):
            self.fail(f"{len(self.data) - self.offset} unexpected bytes after the last entry")


def _camera(reader: _Reader) -> ColmapCamera:
    camera_id, model_id, width, height = reader.take("IiQQ", "CAMERA_ID MODEL_ID WIDTH HEIGHT")
    model = COLMAP_MODEL_IDS.get(model_id, f"unknown model id {model_id}")
    if model not in COLMAP_CAMERA_MODELS:
        reader.fail(
            f"camera {camera_id}: unsupported camera model {model} (supported: {', '.join(COLMAP_CAMERA_MODELS)}); "
            f"{UNDISTORT_HINT}"
        )
    if not (1 <= width <= _MAX_SIDE and 1 <= height <= _MAX_SIDE):
        reader.fail(f"camera {camera_id}: image size {width}x{height} is outside [1, {_MAX_SIDE}]")
    values = reader.array("<f8", COLMAP_CAMERA_MODELS[model][0], "parameters")
    params = reader.finite(values, f"camera {camera_id}: the {model} parameters")
    problem = camera_problem(model, width, height, params)
    if problem is not None:
        reader.fail(f"camera {camera_id}: {problem}")
    return ColmapCamera(int(camera_id), model, int(width), int(height), params.copy())


def read_cameras_binary(path: PathLike) -> Dict[int, ColmapCamera]:
    """Read COLMAP ``cameras.bin`` (models SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        DataFormatError: (a ``ValueError``) an unsupported model, a repeated id, a bad value or a
            truncated file, naming the file and byte offset.
    """
    reader = _Reader(existing_file(path))
    cameras: Dict[int, ColmapCamera] = {}
    for _ in range(reader.count("cameras", 24)):
        camera = _camera(reader)
        if camera.camera_id in cameras:
            reader.fail(f"CAMERA_ID {camera.camera_id} is listed twice")
        cameras[camera.camera_id] = camera
    reader.end()
    return cameras


def _name(reader: _Reader) -> str:
    end = reader.data.find(b"\x00", reader.offset)
    if end < 0:
        reader.fail("file ended early, expected a NUL-terminated image NAME")
    raw = reader.data[reader.offset : end]
    try:
        name = raw.decode("utf-8")
    except UnicodeDecodeError:
        reader.fail(f"image NAME {raw[:40]!r} is not UTF-8")
    reader.offset = end + 1
    return check_relative(name, "image NAME", source=(reader.path, None))


def _check_text_name(reader: _Reader, image_id: int, name: str, offset: int) -> None:
    """Refuse a name that COLMAP's TEXT format cannot hold, at the byte ``offset`` where it starts."""
    problem = text_name_problem(name)
    if problem is not None:
        raise DataFormatError(
            reader.path,
            f"byte {offset}: image {image_id}: NAME {name!r} {problem}; COLMAP allows it, but the model is converted "
            "through COLMAP's TEXT format, which cannot hold it: rename the image file and its entry in the model",
        )


def _image(reader: _Reader, text_names: bool = False) -> ColmapImage:
    image_id, *pose, camera_id = reader.take("I7dI", "IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID")
    pose = reader.finite(pose, f"image {image_id}: the pose")
    if not np.linalg.norm(pose[:4]) > 1e-12:
        reader.fail(f"image {image_id}: the quaternion must be non-zero, got {pose[:4].tolist()}")
    start = reader.offset
    name = _name(reader)
    if text_names:
        _check_text_name(reader, image_id, name, start)
    number = reader.count("2D points", 24)
    points = reader.array(np.dtype([("xy", "<f8", 2), ("id", "<u8")]), number, "2D points")
    ids = points["id"].astype(np.int64)  # 2**64 - 1 wraps to -1, COLMAP's "no 3D point"
    if np.any((ids < 0) & (points["id"] != _NO_POINT)):
        reader.fail(f"image {name!r}: a POINT3D_ID is out of range")
    xys = reader.finite(points["xy"].reshape(-1, 2), f"image {name!r}: the 2D points")
    return ColmapImage(int(image_id), pose[:4].copy(), pose[4:].copy(), int(camera_id), name, xys, ids)


def read_images_binary(path: PathLike) -> Dict[int, ColmapImage]:
    """Read COLMAP ``images.bin``.

    A name is the bytes up to its NUL, exactly: spaces at either end and line breaks are kept, as COLMAP
    stores them (:func:`read_sparse_model` refuses those a TEXT model cannot hold).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        DataFormatError: (a ``ValueError``) a repeated id or name, a bad value, a name that would leave
            the image folder, or a truncated file, naming the file and byte offset.
    """
    return _read_images(existing_file(path))


def _read_images(path: Path, text_names: bool = False) -> Dict[int, ColmapImage]:
    """:func:`read_images_binary`; ``text_names`` also refuses names a TEXT model cannot hold."""
    reader = _Reader(path)
    images: Dict[int, ColmapImage] = {}
    names = set()
    for _ in range(reader.count("images", 73)):
        image = _image(reader, text_names)
        if image.image_id in images or image.name in names:
            reader.fail(f"image {image.image_id} ({image.name!r}) is listed twice")
        images[image.image_id] = image
        names.add(image.name)
    reader.end()
    return images


def _point(reader: _Reader) -> ColmapPoint3D:
    point_id, x, y, z, r, g, b, error, length = reader.take("Q3d3BdQ", "a 3D point")
    if point_id >= 2**63:
        reader.fail(f"POINT3D_ID {point_id} is out of range")
    if length * 8 > len(reader.data) - reader.offset:
        reader.fail(f"point {point_id}: a track of {length} entries cannot fit in the file")
    track = reader.array("<u4", 2 * length, "track entries").astype(np.int64)
    xyz = reader.finite([x, y, z], f"point {point_id}: XYZ")
    if not math.isfinite(error):
        reader.fail(f"point {point_id}: ERROR must be finite, got {error}")
    return ColmapPoint3D(int(point_id), xyz, np.array([r, g, b], np.uint8), float(error), track[0::2], track[1::2])


def read_points3d_binary(path: PathLike) -> Dict[int, ColmapPoint3D]:
    """Read COLMAP ``points3D.bin``.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        DataFormatError: (a ``ValueError``) a repeated id, a bad value or a truncated file, naming the
            file and byte offset.
    """
    reader = _Reader(existing_file(path))
    points: Dict[int, ColmapPoint3D] = {}
    for _ in range(reader.count("3D points", 43)):
        point = _point(reader)
        if point.point3d_id in points:
            reader.fail(f"POINT3D_ID {point.point3d_id} is listed twice")
        points[point.point3d_id] = point
    reader.end()
    return points


def _check_references(model: ColmapModel, folder: Path) -> None:
    for image in model.images.values():
        if image.camera_id not in model.cameras:
            message = f"image {image.name!r} uses camera {image.camera_id}, which cameras.bin does not define"
            raise DataFormatError(folder / "images.bin", message)
        missing = set(image.point3d_ids[image.point3d_ids >= 0].tolist()) - model.points3d.keys()
        if missing:
            message = f"image {image.name!r} observes POINT3D_ID {min(missing)}, which points3D.bin does not define"
            raise DataFormatError(folder / "images.bin", message)
    for point in model.points3d.values():
        missing = set(point.image_ids.tolist()) - model.images.keys()
        if missing:
            message = f"point {point.point3d_id} is seen by IMAGE_ID {min(missing)}, which images.bin does not define"
            raise DataFormatError(folder / "points3D.bin", message)


def read_colmap_model_binary(sparse_dir: PathLike) -> ColmapModel:
    """Read ``cameras.bin``, ``images.bin`` and ``points3D.bin`` from ``sparse_dir``.

    Raises:
        FileNotFoundError: a missing file.
        DataFormatError: (a ``ValueError``) a malformed file, or a reference to a camera, image or
            point that the model does not define.
    """
    return _read_model(Path(sparse_dir))


def _read_model(folder: Path, text_names: bool = False) -> ColmapModel:
    model = ColmapModel(
        read_cameras_binary(folder / "cameras.bin"),
        _read_images(existing_file(folder / "images.bin"), text_names),
        read_points3d_binary(folder / "points3D.bin"),
    )
    _check_references(model, folder)
    return model


def read_sparse_model(sparse_dir: PathLike) -> ColmapModel:
    """Read the COLMAP model in ``sparse_dir``: TEXT (``*.txt``) if ``cameras.txt`` exists, else BINARY.

    The model is one the library can convert (through COLMAP's TEXT format, see
    :mod:`mvsblocks.apps.reconstruct.colmap_input`), so a BINARY model's image names must be ones a TEXT model
    holds: a name that starts or ends with white space or holds a line break (legal in ``images.bin``) is
    refused, naming ``images.bin``, the byte offset of the name and the image; read such a model with
    :func:`read_colmap_model_binary`, which keeps every name as stored.

    Raises:
        FileNotFoundError: neither model is there (naming the files looked for).
        DataFormatError: (a ``ValueError``) a malformed model, or a BINARY image name a TEXT model cannot hold.

    Example:
        >>> model = read_sparse_model("dense/sparse")  # doctest: +SKIP
    """
    folder = Path(sparse_dir)
    if (folder / "cameras.txt").is_file():
        return read_colmap_model(folder)
    if (folder / "cameras.bin").is_file():
        return _read_model(folder, text_names=True)
    raise FileNotFoundError(f"{folder} holds no COLMAP model: neither cameras.txt nor cameras.bin exists")
