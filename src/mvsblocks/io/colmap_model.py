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
from typing import Dict, NamedTuple, Optional, Sequence, Tuple

import numpy as np

__all__ = [
    "COLMAP_CAMERA_MODELS",
    "FOCAL_RATIO_RANGE",
    "UNDISTORT_HINT",
    "ColmapCamera",
    "ColmapImage",
    "ColmapModel",
    "ColmapPoint3D",
    "camera_problem",
    "colmap_intrinsics",
    "qvec_to_rotmat",
    "text_name_problem",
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
#: The focal lengths a camera may have, in units of its image's larger side: from a field of view of about
#: 179.9° (1e-3) to one of about 0.006° (1e4). Anything outside is no camera but a corrupted value.
FOCAL_RATIO_RANGE = (1e-3, 1e4)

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


def _focal_and_principal(model: str, params: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    if model in ("PINHOLE", "OPENCV"):
        return params[:2], params[2:4]
    return params[:1], params[1:3]


def camera_problem(model: str, width: int, height: int, params: np.ndarray) -> Optional[str]:
    """Why a camera's finite values are impossible, or ``None`` when they describe a camera.

    The focal length(s) must be ``> 0`` and within :data:`FOCAL_RATIO_RANGE` times the larger image side;
    the principal point must lie within the image widened by its size on each side
    (``-W <= cx <= 2W``, ``-H <= cy <= 2H``): off-centre principal points are real (crops), absurd ones are not.

    Example:
        >>> camera_problem("PINHOLE", 64, 48, np.array([50.0, 50.0, 32.0, 24.0])) is None
        True
        >>> camera_problem("SIMPLE_PINHOLE", 64, 48, np.array([50.0, 1e9, 24.0]))
        'principal point (1e+09, 24) is outside [-64, 128] x [-48, 96] (the image widened by its size on each side)'
    """
    focal, principal = _focal_and_principal(model, np.asarray(params, dtype=np.float64))
    if not np.all(focal > 0):
        return f"focal length(s) must be > 0, got {focal.tolist()}"
    side = max(int(width), int(height))
    low, high = (ratio * side for ratio in FOCAL_RATIO_RANGE)
    if not np.all((focal >= low) & (focal <= high)):
        shown = " ".join(f"{f:.6g}" for f in focal)
        ratios = f"{FOCAL_RATIO_RANGE[0]:g} to {FOCAL_RATIO_RANGE[1]:g} times the larger side {side}"
        return f"focal length(s) {shown} are outside [{low:g}, {high:g}] ({ratios})"
    (cx, cy), (w, h) = principal, (int(width), int(height))
    if not (-w <= cx <= 2 * w and -h <= cy <= 2 * h):
        return (
            f"principal point ({cx:.6g}, {cy:.6g}) is outside [{-w}, {2 * w}] x [{-h}, {2 * h}] (the image widened by "
            "its size on each side)"
        )
    return None


def text_name_problem(name: str) -> Optional[str]:
    """Why COLMAP's TEXT format cannot hold the image name ``name``, or ``None`` when it can.

    ``images.txt`` ends a name at the end of its line, and its lines are stripped: a name that starts or ends
    with white space, or holds a line break, does not read back as itself (``images.bin`` holds any name).

    Example:
        >>> text_name_problem("a b.png") is None, text_name_problem("a.png ")
        (True, 'starts or ends with white space')
    """
    if "\n" in name or "\r" in name:
        return "holds a line break"
    if name != name.strip():
        return "starts or ends with white space"
    return None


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
