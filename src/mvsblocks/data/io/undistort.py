"""Undistorting COLMAP cameras, images and keypoints with kornia (what ``colmap image_undistorter`` does).

The undistorted camera keeps the image size and the focal lengths and principal point of the
distorted one (kornia's ``undistort_image`` has no ``new_K``, like ``cv2.undistort`` by default):
pixels whose ray falls outside the distorted image are black.

Convention:
    COLMAP's radial models (``SIMPLE_RADIAL``: ``k``; ``RADIAL``: ``k1 k2``) and ``OPENCV``
    (``k1 k2 p1 p2``) are OpenCV's Brown–Conrady model with the missing coefficients zero
    (:func:`colmap_distortion`). The maps are built in the library's pixel convention (integer pixel
    centres, :func:`~mvsblocks.data.io.colmap_intrinsics`); keypoints stay in COLMAP's (+0.5).
"""

from __future__ import annotations

from typing import Tuple

import numpy as np
import torch
from kornia.geometry.calibration import undistort_image, undistort_points

from mvsblocks.data.io.colmap_model import COLMAP_CAMERA_MODELS, ColmapCamera, ColmapImage, colmap_intrinsics

__all__ = [
    "colmap_distortion",
    "has_distortion",
    "pinhole_camera",
    "undistort_colmap_image",
    "undistort_keypoints",
]


def colmap_distortion(camera: ColmapCamera) -> np.ndarray:
    """OpenCV's coefficients ``(k1, k2, p1, p2)`` of a COLMAP camera, float64 ``(4,)``.

    Raises:
        ValueError: a model other than those in ``COLMAP_CAMERA_MODELS``.

    Example:
        >>> colmap_distortion(ColmapCamera(1, "RADIAL", 64, 48, np.array([50.0, 32, 24, 0.1, -0.01]))).tolist()
        [0.1, -0.01, 0.0, 0.0]
    """
    if camera.model not in COLMAP_CAMERA_MODELS:
        raise ValueError(f"camera {camera.camera_id}: unsupported model {camera.model!r}")
    params = np.asarray(camera.params, dtype=np.float64)
    coefficients = np.zeros(4)
    if camera.model == "SIMPLE_RADIAL":
        coefficients[0] = params[3]
    elif camera.model == "RADIAL":
        coefficients[:2] = params[3:5]
    elif camera.model == "OPENCV":
        coefficients[:] = params[4:8]
    return coefficients


def has_distortion(camera: ColmapCamera) -> bool:
    """Whether a COLMAP camera has any non-zero distortion coefficient."""
    return bool(np.any(colmap_distortion(camera) != 0))


def pinhole_camera(camera: ColmapCamera) -> ColmapCamera:
    """The ``PINHOLE`` camera (same id, size, focal lengths and principal point) of a COLMAP camera.

    Example:
        >>> pinhole_camera(ColmapCamera(3, "SIMPLE_RADIAL", 64, 48, np.array([50.0, 32, 24, 0.1]))).params.tolist()
        [50.0, 50.0, 32.0, 24.0]
    """
    params = np.asarray(camera.params, dtype=np.float64)
    if camera.model in ("PINHOLE", "OPENCV"):
        fx, fy, cx, cy = params[:4]
    else:
        fx, cx, cy = params[:3]
        fy = fx
    return ColmapCamera(camera.camera_id, "PINHOLE", camera.width, camera.height, np.array([fx, fy, cx, cy]))


def _intrinsics_and_distortion(camera: ColmapCamera) -> Tuple[torch.Tensor, torch.Tensor]:
    K = torch.from_numpy(colmap_intrinsics(pinhole_camera(camera)))
    return K, torch.from_numpy(colmap_distortion(camera))


def undistort_colmap_image(image: np.ndarray, camera: ColmapCamera) -> np.ndarray:
    """The image the :func:`pinhole_camera` of ``camera`` would take.

    Args:
        image: ``(H, W, 3)`` float in ``[0, 1]`` taken by ``camera`` (``H, W`` its size).

    Returns:
        ``(H, W, 3)`` float32 in ``[0, 1]``; black where the ray leaves the distorted image.

    Raises:
        ValueError: ``image`` does not have the camera's size.

    Example:
        >>> cam = ColmapCamera(1, "SIMPLE_RADIAL", 8, 6, np.array([10.0, 4, 3, 0.0]))
        >>> bool(np.allclose(undistort_colmap_image(np.full((6, 8, 3), 0.5), cam), 0.5))
        True
    """
    if image.shape[:2] != (camera.height, camera.width) or image.ndim != 3:
        raise ValueError(
            f"`image` must be (H, W, 3) with the size of camera {camera.camera_id} "
            f"({camera.height}x{camera.width}), got {image.shape}"
        )
    K, dist = _intrinsics_and_distortion(camera)
    tensor = torch.from_numpy(np.ascontiguousarray(image, dtype=np.float64)).permute(2, 0, 1)
    out = undistort_image(tensor, K, dist)
    return out.permute(1, 2, 0).clamp(0.0, 1.0).numpy().astype(np.float32)


def undistort_keypoints(image: ColmapImage, camera: ColmapCamera) -> ColmapImage:
    """``image`` with its keypoints ``xys`` moved to where the :func:`pinhole_camera` sees them.

    The keypoints are in COLMAP's pixel convention before and after.
    """
    if image.xys.shape[0] == 0 or not has_distortion(camera):
        return image
    K, dist = _intrinsics_and_distortion(camera)
    points = torch.from_numpy(np.asarray(image.xys, dtype=np.float64) - 0.5)
    moved = undistort_points(points, K, dist).numpy() + 0.5
    return image._replace(xys=moved)
