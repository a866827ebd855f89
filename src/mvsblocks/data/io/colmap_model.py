"""The COLMAP sparse-model types and how their cameras map onto the library's conventions.

Convention:
    COLMAP puts the centre of the top-left pixel at ``(0.5, 0.5)``; this library puts it at
    ``(0, 0)``. :func:`colmap_intrinsics` therefore subtracts 0.5 from the principal point (turn
    this off with ``pixel_offset=0.0`` to copy COLMAP's numbers unchanged). ``images.txt`` stores the
    world→camera rotation as a unit quaternion ``qw qx qy qz`` (Hamilton convention) and the
    translation ``t``, which is exactly the library's extrinsic ``[R | t]`` with OpenCV axes.
"""

from __future__ import annotations

import logging
from typing import Dict, NamedTuple, Sequence, Tuple

import numpy as np

__all__ = [
    "COLMAP_CAMERA_MODELS",
    "UNDISTORT_HINT",
    "ColmapCamera",
    "ColmapImage",
    "ColmapModel",
    "ColmapPoint3D",
    "colmap_intrinsics",
    "qvec_to_rotmat",
]

logger = logging.getLogger(__name__)

#: Number of parameters of each supported camera model, and the indices of its distortion coefficients.
COLMAP_CAMERA_MODELS: Dict[str, Tuple[int, Tuple[int, ...]]] = {
    "SIMPLE_PINHOLE": (3, ()),  # f cx cy
    "PINHOLE": (4, ()),  # fx fy cx cy
    "SIMPLE_RADIAL": (4, (3,)),  # f cx cy k
    "RADIAL": (5, (3, 4)),  # f cx cy k1 k2
    "OPENCV": (8, (4, 5, 6, 7)),  # fx fy cx cy k1 k2 p1 p2
}
#: What to do about an unsupported or distorted camera (appended to the error messages).
UNDISTORT_HINT = "undistort the images with `colmap image_undistorter`, which writes PINHOLE cameras"


class ColmapCamera(NamedTuple):
    """One line of ``cameras.txt``: ``CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]``."""

    camera_id: int
    model: str
    width: int
    height: int
    params: np.ndarray


class ColmapImage(NamedTuple):
    """One entry of ``images.txt``.

    Attributes:
        image_id, camera_id, name: as in the file.
        qvec: ``(4,)`` unit quaternion ``qw qx qy qz`` of the world→camera rotation.
        tvec: ``(3,)`` world→camera translation.
        xys: ``(N, 2)`` keypoints (COLMAP pixel convention).
        point3d_ids: ``(N,)`` int64, ``-1`` where the keypoint has no 3D point.
    """

    image_id: int
    qvec: np.ndarray
    tvec: np.ndarray
    camera_id: int
    name: str
    xys: np.ndarray
    point3d_ids: np.ndarray

    def extrinsic(self) -> np.ndarray:
        """World→camera ``(4, 4)`` float64."""
        extrinsic = np.eye(4)
        extrinsic[:3, :3] = qvec_to_rotmat(self.qvec)
        extrinsic[:3, 3] = self.tvec
        return extrinsic


class ColmapPoint3D(NamedTuple):
    """One line of ``points3D.txt``: ``POINT3D_ID X Y Z R G B ERROR TRACK[] as (IMAGE_ID, POINT2D_IDX)``."""

    point3d_id: int
    xyz: np.ndarray
    rgb: np.ndarray
    error: float
    image_ids: np.ndarray
    point2d_idxs: np.ndarray


class ColmapModel(NamedTuple):
    """A sparse model: dicts keyed by the COLMAP ids."""

    cameras: Dict[int, ColmapCamera]
    images: Dict[int, ColmapImage]
    points3d: Dict[int, ColmapPoint3D]


def qvec_to_rotmat(qvec: Sequence[float]) -> np.ndarray:
    """The rotation matrix ``(3, 3)`` of a quaternion ``(qw, qx, qy, qz)`` (normalised first).

    Example:
        >>> s = np.sqrt(0.5)  # 90 degrees about z
        >>> (np.round(qvec_to_rotmat([s, 0, 0, s]), 6) + 0.0).tolist()
        [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    """
    q = np.asarray(qvec, dtype=np.float64)
    norm = np.linalg.norm(q)
    if q.shape != (4,) or not np.isfinite(norm) or norm < 1e-12:
        raise ValueError(f"`qvec` must be a non-zero quaternion (qw, qx, qy, qz), got {qvec!r}")
    w, x, y, z = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def colmap_intrinsics(
    camera: ColmapCamera, *, ignore_distortion: bool = False, pixel_offset: float = 0.5
) -> np.ndarray:
    """``K (3, 3)`` of a COLMAP camera in the library's pixel convention.

    Args:
        camera: a pinhole or radial camera.
        ignore_distortion: accept non-zero distortion coefficients (with a warning) and drop them.
            Otherwise they raise, since depth maps of distorted images do not fit a pinhole model.
        pixel_offset: subtracted from the principal point (COLMAP pixel centres are at +0.5).

    Raises:
        ValueError: non-zero distortion without ``ignore_distortion``.

    Example:
        >>> cam = ColmapCamera(1, "SIMPLE_RADIAL", 64, 48, np.array([50.0, 32.0, 24.0, 0.0]))
        >>> colmap_intrinsics(cam)[:2, 2].tolist()
        [31.5, 23.5]
    """
    params = np.asarray(camera.params, dtype=np.float64)
    if camera.model not in COLMAP_CAMERA_MODELS:
        raise ValueError(f"camera {camera.camera_id}: unsupported model {camera.model!r}; {UNDISTORT_HINT}")
    distortion = params[list(COLMAP_CAMERA_MODELS[camera.model][1])]
    if np.any(distortion != 0):
        message = (
            f"camera {camera.camera_id} ({camera.model}) has non-zero distortion {distortion.tolist()}; "
            f"{UNDISTORT_HINT}"
        )
        if not ignore_distortion:
            raise ValueError(message + ", or pass ignore_distortion=True to drop it")
        logger.warning("%s; ignoring it because ignore_distortion=True", message)
    if camera.model in ("PINHOLE", "OPENCV"):
        fx, fy, cx, cy = params[:4]
    else:
        fx, cx, cy = params[:3]
        fy = fx
    return np.array([[fx, 0.0, cx - pixel_offset], [0.0, fy, cy - pixel_offset], [0.0, 0.0, 1.0]])
