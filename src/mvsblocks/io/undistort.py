"""Undistorting COLMAP cameras, images and keypoints with kornia (what ``colmap image_undistorter`` does).

The undistorted camera keeps the focal lengths and principal point of the distorted one (kornia's
``undistort_image`` has no ``new_K``, like ``cv2.undistort`` by default): pixels whose ray falls outside
the distorted image would be black. :func:`valid_crop` finds the largest rectangle free of them, and
:func:`crop_camera` / :func:`crop_keypoints` move the camera and keypoints into it, so that no black
border reaches a depth estimator.

Convention:
    COLMAP's radial models (``SIMPLE_RADIAL``: ``k``; ``RADIAL``: ``k1 k2``) and ``OPENCV``
    (``k1 k2 p1 p2``) are OpenCV's Brown–Conrady model with the missing coefficients zero
    (:func:`colmap_distortion`). The maps are built in the library's pixel convention (integer pixel
    centres, :func:`~mvsblocks.io.colmap_intrinsics`); keypoints stay in COLMAP's (+0.5).
"""

from __future__ import annotations

from typing import NamedTuple, Tuple

import numpy as np
import torch
from kornia.geometry.calibration import distort_points, undistort_image, undistort_points

from mvsblocks.io.colmap_model import COLMAP_CAMERA_MODELS, ColmapCamera, ColmapImage, colmap_intrinsics

__all__ = [
    "Crop",
    "colmap_distortion",
    "crop_camera",
    "crop_keypoints",
    "has_distortion",
    "pinhole_camera",
    "undistort_colmap_image",
    "undistort_keypoints",
    "valid_crop",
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


class Crop(NamedTuple):
    """A pixel rectangle ``[x0, x1) × [y0, y1)`` of an image (library pixels, integer centres)."""

    x0: int
    y0: int
    x1: int
    y1: int


def _valid_pixels(camera: ColmapCamera) -> torch.Tensor:
    """``(H, W)`` bool: the undistorted pixel's ray lands inside the distorted image."""
    K, dist = _intrinsics_and_distortion(camera)
    H, W = camera.height, camera.width
    v, u = torch.meshgrid(torch.arange(H, dtype=torch.float64), torch.arange(W, dtype=torch.float64), indexing="ij")
    source = distort_points(torch.stack([u.reshape(-1), v.reshape(-1)], -1), K, dist).view(H, W, 2)
    x, y = source[..., 0], source[..., 1]
    return (x >= 0) & (x <= W - 1) & (y >= 0) & (y <= H - 1)  # bilinear taps all inside


def valid_crop(camera: ColmapCamera) -> Crop:
    """The rectangle of the undistorted image of ``camera`` whose every pixel sees the distorted image.

    Greedy: starting from the whole image, the side whose row or column holds the most invalid pixels
    moves in by one pixel until none is left; a camera without distortion keeps its whole image.

    Example:
        >>> cam = ColmapCamera(1, "SIMPLE_RADIAL", 64, 48, np.array([40.0, 32, 24, 0.3]))
        >>> box = valid_crop(cam)
        >>> 0 < box.x0 < box.x1 < 64 and 0 < box.y0 < box.y1 < 48
        True
    """
    if not has_distortion(camera):
        return Crop(0, 0, camera.width, camera.height)
    valid = _valid_pixels(camera)
    x0, y0, x1, y1 = 0, 0, camera.width, camera.height
    while x1 - x0 > 1 and y1 - y0 > 1:
        box = ~valid[y0:y1, x0:x1]
        sides = [int(box[:, 0].sum()), int(box[0].sum()), int(box[:, -1].sum()), int(box[-1].sum())]
        worst = int(np.argmax(sides))
        if sides[worst] == 0:
            break
        x0, y0, x1, y1 = (x0 + (worst == 0), y0 + (worst == 1), x1 - (worst == 2), y1 - (worst == 3))
    return Crop(x0, y0, x1, y1)


def crop_camera(camera: ColmapCamera, crop: Crop) -> ColmapCamera:
    """The :func:`pinhole_camera` of ``camera`` cropped to ``crop`` (size and principal point move).

    Example:
        >>> cam = ColmapCamera(2, "PINHOLE", 64, 48, np.array([40.0, 41, 32, 24]))
        >>> c = crop_camera(cam, Crop(4, 2, 60, 46))
        >>> c.width, c.height, c.params.tolist()
        (56, 44, [40.0, 41.0, 28.0, 22.0])
    """
    fx, fy, cx, cy = pinhole_camera(camera).params
    width, height = crop.x1 - crop.x0, crop.y1 - crop.y0
    return ColmapCamera(camera.camera_id, "PINHOLE", width, height, np.array([fx, fy, cx - crop.x0, cy - crop.y0]))


def crop_keypoints(image: ColmapImage, crop: Crop) -> ColmapImage:
    """``image`` with its keypoints in the cropped image's pixels (keypoints outside it are kept)."""
    if image.xys.shape[0] == 0:
        return image
    return image._replace(xys=np.asarray(image.xys, dtype=np.float64) - np.array([crop.x0, crop.y0], dtype=np.float64))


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
