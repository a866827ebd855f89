"""A preview image of a coloured point cloud: a z-buffered splat seen by a pinhole camera (numpy only).

Convention:
    ``intrinsics`` is ``K (3, 3)`` at the rendered ``(height, width)``, pixel centres at integer
    coordinates; ``extrinsics`` is world→camera ``(4, 4)``, OpenCV axes (+z forward, +y down). Each
    point covers a ``(2 r + 1)²`` square of pixels; the nearest point wins each pixel.

Example:
    >>> import numpy as np
    >>> K = np.array([[10.0, 0, 4], [0, 10, 4], [0, 0, 1]])
    >>> points = np.array([[0.0, 0, 10], [0.0, 0, 5]])  # both on the optical axis, the second nearer
    >>> colors = np.array([[255, 0, 0], [0, 0, 255]], dtype=np.uint8)
    >>> image = render_points(points, colors, K, np.eye(4), 9, 9, radius=0, depth_cue=0.0)
    >>> image[4, 4].tolist(), image[0, 0].tolist()
    ([0, 0, 255], [255, 255, 255])
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["orbit_extrinsics", "render_points"]


def _as_array(value: Any, name: str, shape: tuple, dtype=np.float64) -> np.ndarray:
    array = value.detach().cpu().numpy() if hasattr(value, "detach") else np.asarray(value)
    if array.ndim != len(shape) or any(s is not None and a != s for a, s in zip(array.shape, shape)):
        wanted = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"`{name}` must have shape {wanted}, got {tuple(array.shape)}")
    return array.astype(dtype, copy=False)


def render_points(
    points: Any,
    colors: Any,
    intrinsics: Any,
    extrinsics: Any,
    height: int,
    width: int,
    *,
    radius: int = 1,
    background: tuple[int, int, int] = (255, 255, 255),
    depth_cue: float = 0.35,
) -> np.ndarray:
    """Render ``points`` ``(N, 3)`` with ``colors`` ``(N, 3)`` (uint8) as an ``(height, width, 3)`` uint8 image.

    Args:
        points: world points (numpy or torch).
        colors: their uint8 RGB colours.
        intrinsics: ``K (3, 3)`` at ``(height, width)``.
        extrinsics: world→camera ``(4, 4)``.
        height: image height in pixels.
        width: image width in pixels.
        radius: splat half-size in pixels (0: one pixel per point).
        background: RGB of the pixels no point reaches.
        depth_cue: how much the farthest points are darkened (0: not at all), to show the shape.

    Returns:
        The image, uint8.
    """
    xyz = _as_array(points, "points", (None, 3))
    rgb = _as_array(colors, "colors", (xyz.shape[0], 3), np.float64)
    K = _as_array(intrinsics, "intrinsics", (3, 3))
    E = _as_array(extrinsics, "extrinsics", (4, 4))
    image = np.empty((height, width, 3), dtype=np.uint8)
    image[:] = np.asarray(background, dtype=np.uint8)
    cam = xyz @ E[:3, :3].T + E[:3, 3]
    front = np.isfinite(cam).all(1) & (cam[:, 2] > 1e-9)
    cam, rgb = cam[front], rgb[front]
    if cam.shape[0] == 0:
        return image
    pix = cam @ K.T
    u, v, z = np.rint(pix[:, 0] / pix[:, 2]), np.rint(pix[:, 1] / pix[:, 2]), cam[:, 2]
    near, far = np.percentile(z, 2), np.percentile(z, 98)
    shade = 1.0 - depth_cue * np.clip((z - near) / max(far - near, 1e-9), 0.0, 1.0)
    rgb = np.clip(rgb * shade[:, None], 0, 255)
    offsets = np.arange(-radius, radius + 1)
    du, dv = (a.ravel() for a in np.meshgrid(offsets, offsets))
    su, sv = (u[:, None] + du).ravel(), (v[:, None] + dv).ravel()
    sz, index = np.repeat(z, du.size), np.repeat(np.arange(z.size), du.size)
    inside = (su >= 0) & (su < width) & (sv >= 0) & (sv < height)
    pixel = (sv[inside] * width + su[inside]).astype(np.int64)
    order = np.lexsort((sz[inside], pixel))  # by pixel, then nearest first
    pixel, index = pixel[order], index[inside][order]
    first = np.ones(pixel.size, dtype=bool)
    first[1:] = pixel[1:] != pixel[:-1]
    image.reshape(-1, 3)[pixel[first]] = np.rint(rgb[index[first]]).astype(np.uint8)
    return image


def orbit_extrinsics(extrinsics: Any, center: Any, degrees: float) -> np.ndarray:
    """The camera ``extrinsics`` (world→camera ``(4, 4)``) orbited by ``degrees`` about ``center`` (world).

    The rotation axis is the camera's own vertical (+y) through ``center``, so the object stays in view
    and turns left-to-right; 0 degrees returns the camera unchanged.

    Example:
        >>> E = orbit_extrinsics(np.eye(4), [0.0, 0.0, 10.0], 90.0)
        >>> np.round(E[:3, :3] @ np.array([0.0, 0.0, 10.0]) + E[:3, 3], 6).tolist()  # the centre stays put
        [0.0, 0.0, 10.0]
    """
    E = _as_array(extrinsics, "extrinsics", (4, 4))
    c_world = _as_array(center, "center", (3,))
    c_cam = E[:3, :3] @ c_world + E[:3, 3]
    a = math.radians(degrees)
    R = np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]])
    turn = np.eye(4)
    turn[:3, :3], turn[:3, 3] = R, c_cam - R @ c_cam
    return turn @ E
