"""Colour images and binary masks through Pillow (an optional dependency: ``pip install pillow``).

Convention:
    Images are ``(H, W, 3)`` float32 in ``[0, 1]``, row 0 at the top; masks are ``(H, W)`` bool.
"""

from __future__ import annotations

from typing import Any, Tuple

import numpy as np

from mvsblocks.data.io._common import PathLike, existing_file, output_file, to_numpy

__all__ = ["read_image", "read_image_size", "read_mask", "write_image", "write_mask"]

_HIGH_BIT_MODES = ("I;16", "I;16L", "I;16B", "I;16N", "I")


def _pillow() -> Any:
    """Import :mod:`PIL.Image`, or raise an ``ImportError`` that says how to install it."""
    try:
        from PIL import Image
    except ImportError as error:  # pragma: no cover - depends on the environment
        raise ImportError(
            "mvsblocks image IO needs Pillow: `pip install pillow` (or `pip install mvsblocks[cli]`)"
        ) from error
    return Image


def _open(path: PathLike) -> Any:
    image_module = _pillow()
    path = existing_file(path)
    try:
        with image_module.open(path) as image:
            image.load()
            return image.copy()
    except (OSError, SyntaxError) as error:
        raise ValueError(f"{path}: not a readable image ({error})") from error


def _grey01(image: Any) -> np.ndarray:
    """``(H, W)`` float32 in [0, 1] from any Pillow image (16-bit and float modes included)."""
    if image.mode in _HIGH_BIT_MODES:
        return np.asarray(image, dtype=np.float32) / 65535.0
    if image.mode == "F":
        return np.asarray(image, dtype=np.float32)
    return np.asarray(image.convert("L"), dtype=np.float32) / 255.0


def read_image(path: PathLike) -> np.ndarray:
    """Read a PNG/JPEG (any Pillow format) as RGB.

    Args:
        path: the image file. Grey, palette, RGBA (alpha dropped) and 16-bit grey are converted to RGB.

    Returns:
        ``(H, W, 3)`` float32 in ``[0, 1]``.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: the file is not an image Pillow can read.
        ImportError: Pillow is not installed (the message gives the pip command).

    Example:
        >>> import tempfile, os
        >>> f = os.path.join(tempfile.mkdtemp(), "a.png")
        >>> write_image(f, np.full((2, 3, 3), 0.5))
        >>> read_image(f).shape
        (2, 3, 3)
    """
    image = _open(path)
    if image.mode in _HIGH_BIT_MODES or image.mode == "F":
        return np.repeat(_grey01(image)[..., None], 3, axis=2)
    return np.asarray(image.convert("RGB"), dtype=np.float32) / 255.0


def read_mask(path: PathLike, threshold: float = 10.0 / 255.0) -> np.ndarray:
    """Read a mask image (e.g. DTU's ``depth_visual_XXXX.png``) as ``grey > threshold``.

    Args:
        path: the image file; colour images are converted to grey.
        threshold: in ``[0, 1]`` units (the default is 10/255, as the CasMVSNet DTU loader uses).

    Returns:
        ``(H, W)`` bool.

    Example:
        >>> import tempfile, os
        >>> f = os.path.join(tempfile.mkdtemp(), "m.png")
        >>> write_mask(f, np.eye(3, dtype=bool))
        >>> int(read_mask(f).sum())
        3
    """
    return _grey01(_open(path)) > threshold


def read_image_size(path: PathLike) -> Tuple[int, int]:
    """The ``(H, W)`` of an image file, read from its header (the pixels are not decoded).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: the file is not an image Pillow can read.
        ImportError: Pillow is not installed (the message gives the pip command).

    Example:
        >>> import tempfile, os
        >>> f = os.path.join(tempfile.mkdtemp(), "a.png")
        >>> write_image(f, np.zeros((2, 3, 3)))
        >>> read_image_size(f)
        (2, 3)
    """
    image_module = _pillow()
    path = existing_file(path)
    try:
        with image_module.open(path) as image:
            width, height = image.size
    except (OSError, SyntaxError) as error:
        raise ValueError(f"{path}: not a readable image ({error})") from error
    return height, width


def _as_uint8(array: Any, name: str) -> np.ndarray:
    data = to_numpy(array)
    if data.ndim == 3 and data.shape[2] == 1:
        data = data[..., 0]
    if not (data.ndim == 2 or (data.ndim == 3 and data.shape[2] == 3)) or 0 in data.shape:
        raise ValueError(f"`{name}` must have shape (H, W, 3), (H, W, 1) or (H, W), got {data.shape}")
    if data.dtype == np.uint8:
        return data
    if data.dtype == bool:
        return data.astype(np.uint8) * 255
    if not np.issubdtype(data.dtype, np.floating):
        raise ValueError(f"`{name}` must be float in [0, 1], bool or uint8, got dtype {data.dtype}")
    if not np.isfinite(data).all():
        raise ValueError(f"`{name}` must be finite, but it contains NaN or inf")
    return np.round(np.clip(data, 0.0, 1.0) * 255.0).astype(np.uint8)


def write_image(path: PathLike, array: Any, *, overwrite: bool = False, quality: int = 95) -> None:
    """Write an 8-bit image; the format follows the suffix (``.png`` lossless, ``.jpg`` lossy).

    Args:
        path: the file to create (parent folders are created).
        array: ``(H, W, 3)``, ``(H, W, 1)`` or ``(H, W)``; float in ``[0, 1]`` (clipped, rounded to
            8 bits), bool or uint8; numpy or torch.
        overwrite: replace an existing file.
        quality: JPEG quality (ignored for other formats).

    Raises:
        ValueError: bad shape/dtype or a suffix Pillow cannot write.
        FileExistsError: ``path`` exists and ``overwrite`` is False.

    Example:
        >>> import tempfile, os
        >>> f = os.path.join(tempfile.mkdtemp(), "a.jpg")
        >>> write_image(f, np.zeros((8, 8, 3)))
        >>> bool(read_image(f).max() < 0.02)
        True
    """
    image_module = _pillow()
    data = _as_uint8(array, "array")
    suffix = str(path).lower().rsplit(".", 1)[-1] if "." in str(path) else ""
    if "." + suffix not in image_module.registered_extensions():
        raise ValueError(f"{path}: unknown image suffix; use .png or .jpg")
    path = output_file(path, overwrite)
    image = image_module.fromarray(data)
    options = {"quality": int(quality)} if suffix in ("jpg", "jpeg") else {}
    image.save(path, **options)


def write_mask(path: PathLike, mask: Any, *, overwrite: bool = False) -> None:
    """Write a boolean mask ``(H, W)`` as an 8-bit grey PNG with values 0 / 255.

    Example:
        >>> import tempfile, os
        >>> f = os.path.join(tempfile.mkdtemp(), "m.png")
        >>> write_mask(f, np.ones((2, 2), dtype=bool))
        >>> bool(read_mask(f).all())
        True
    """
    data = to_numpy(mask)
    if data.ndim != 2:
        raise ValueError(f"`mask` must have shape (H, W), got {data.shape}")
    write_image(path, data.astype(bool), overwrite=overwrite)
