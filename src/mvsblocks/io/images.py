"""Colour images and binary masks through Pillow (an optional dependency: ``pip install pillow``).

Convention:
    Images are ``(H, W, 3)`` float32 in ``[0, 1]``, row 0 at the top; masks are ``(H, W)`` bool.
"""

from __future__ import annotations

import warnings
from typing import Any, Tuple

import numpy as np

from mvsblocks.io._common import PathLike, existing_file, to_numpy
from mvsblocks.io.atomic import atomic_file
from mvsblocks.io.errors import DataFormatError

__all__ = ["MAX_IMAGE_PIXELS", "read_image", "read_image_size", "read_mask", "write_image", "write_mask"]

_HIGH_BIT_MODES = ("I;16", "I;16L", "I;16B", "I;16N", "I", "F")
#: The most pixels an image may have; larger headers are refused before decoding (Pillow's own
#: decompression-bomb limit is left as the user set it; this one applies to the files read here).
MAX_IMAGE_PIXELS = 1 << 26


def _pillow() -> Any:
    """Import :mod:`PIL.Image`, or raise an ``ImportError`` that says how to install it."""
    try:
        from PIL import Image
    except ImportError as error:  # pragma: no cover - depends on the environment
        raise ImportError(
            "mvsblocks image IO needs Pillow: `pip install pillow` (or `pip install mvsblocks[cli]`)"
        ) from error
    return Image


def _open(path: PathLike, decode: bool = True) -> Any:
    """The decoded first frame of an image file (or its ``(W, H)`` size), refusing bombs before decoding."""
    image_module = _pillow()
    path = existing_file(path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", image_module.DecompressionBombWarning)
            with image_module.open(path) as image:
                _check_pixels(image.size, path)
                if not decode:
                    return image.size
                image.verify()  # chunk checksums and truncation (PNG), before decoding
            with image_module.open(path) as image:
                image.load()
                return image.copy()
    except DataFormatError:
        raise
    except (image_module.DecompressionBombError, image_module.DecompressionBombWarning) as error:
        raise DataFormatError(path, f"refused as a decompression bomb ({error})") from error
    except Exception as error:  # any decoder failure of an untrusted file is a malformed file
        raise DataFormatError(path, f"not a readable image ({type(error).__name__}: {error})") from error


def _check_pixels(size: Tuple[int, int], path: PathLike) -> None:
    width, height = size
    if width < 1 or height < 1 or width * height > MAX_IMAGE_PIXELS:
        message = f"image size {width}x{height} is outside [1, MAX_IMAGE_PIXELS={MAX_IMAGE_PIXELS}] pixels"
        raise DataFormatError(path, message + " (refused as a decompression bomb or a corrupt header)")


def _grey01(image: Any, path: PathLike) -> np.ndarray:
    """``(H, W)`` float32 in [0, 1] from a 16-bit, 32-bit integer or float Pillow image."""
    if image.mode.startswith("I;16"):
        return np.asarray(image).astype(np.float32) / 65535.0
    values = np.asarray(image)
    span = f"[{values.min()}, {values.max()}]"
    if image.mode == "I" and (values.min() < 0 or values.max() > 65535):
        raise DataFormatError(path, f"32-bit integer image values must lie in [0, 65535] (16-bit data), got {span}")
    if image.mode == "I":
        return values.astype(np.float32) / 65535.0
    if not (np.isfinite(values).all() and values.min() >= 0.0 and values.max() <= 1.0):
        raise DataFormatError(path, f"float image values must be finite and in [0, 1], got {span}")
    return values.astype(np.float32)


def _channels01(image: Any, path: PathLike, mode: str) -> np.ndarray:
    """``(H, W)`` grey (``mode="L"``) or ``(H, W, 3)`` RGB (``"RGB"``) float32 in [0, 1]."""
    if image.mode in _HIGH_BIT_MODES:
        grey = _grey01(image, path)
        return grey if mode == "L" else np.repeat(grey[..., None], 3, axis=2)
    try:
        converted = image.convert(mode)
    except ValueError as error:
        raise DataFormatError(path, f"cannot convert a {image.mode!r} image to {mode} ({error})") from error
    return np.asarray(converted, dtype=np.float32) / 255.0


def read_image(path: PathLike) -> np.ndarray:
    """Read a PNG/JPEG (any Pillow format) as RGB.

    Args:
        path: the image file. Every Pillow mode is converted to RGB: 8-bit grey, palette, RGBA and
            grey+alpha (alpha dropped), CMYK, ... divided by 255; 16-bit grey (``I;16*``, and ``I``
            holding 16-bit data) divided by 65535; float (``F``, e.g. a float TIFF) as stored, which
            must lie in [0, 1]. (Pillow decodes 16-bit RGB PNGs to 8 bits per channel.)

    Returns:
        ``(H, W, 3)`` float32 in ``[0, 1]``.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        DataFormatError: (a ``ValueError``) the file is not an image Pillow can read (truncated,
            corrupt), it has more than :data:`MAX_IMAGE_PIXELS` pixels, or its values cannot be mapped
            to [0, 1] (``I`` values outside [0, 65535], ``F`` values outside [0, 1] or not finite).
        ImportError: Pillow is not installed (the message gives the pip command).

    Example:
        >>> import tempfile, os
        >>> f = os.path.join(tempfile.mkdtemp(), "a.png")
        >>> write_image(f, np.full((2, 3, 3), 0.5))
        >>> read_image(f).shape
        (2, 3, 3)
    """
    return _channels01(_open(path), path, "RGB")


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
    return _channels01(_open(path), path, "L") > threshold


def read_image_size(path: PathLike) -> Tuple[int, int]:
    """The ``(H, W)`` of an image file, read from its header (the pixels are not decoded).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        DataFormatError: (a ``ValueError``) the file is not an image Pillow can read, or it has more
            than :data:`MAX_IMAGE_PIXELS` pixels.
        ImportError: Pillow is not installed (the message gives the pip command).

    Example:
        >>> import tempfile, os
        >>> f = os.path.join(tempfile.mkdtemp(), "a.png")
        >>> write_image(f, np.zeros((2, 3, 3)))
        >>> read_image_size(f)
        (2, 3)
    """
    width, height = _open(path, decode=False)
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
    image = image_module.fromarray(data)
    options = {"quality": int(quality)} if suffix in ("jpg", "jpeg") else {}
    with atomic_file(path, overwrite) as temporary:
        image.save(temporary, format=image_module.registered_extensions()["." + suffix], **options)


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
