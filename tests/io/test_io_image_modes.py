"""read_image returns (H, W, 3) float32 in [0, 1] whatever the stored dtype and Pillow mode.

Oracles: the arrays the files were made from (8-bit / 255, 16-bit / 65535, float as stored); the
16-bit PNGs are encoded by hand so the expected values do not come from the reader's own library.
"""

import struct
import zlib

import numpy as np
import pytest

from mvsblocks.io import DataFormatError, read_image, read_mask

PIL = pytest.importorskip("PIL.Image")

RNG = np.random.default_rng(7)
GREY8 = RNG.integers(0, 256, size=(5, 6)).astype(np.uint8)
RGB8 = RNG.integers(0, 256, size=(5, 6, 3)).astype(np.uint8)
GREY16 = RNG.integers(0, 65536, size=(5, 6)).astype(np.uint16)
RGB16 = RNG.integers(0, 65536, size=(5, 6, 3)).astype(np.uint16)


def _png16(array: np.ndarray) -> bytes:
    """A 16-bit grey (colour type 0) or RGB (type 2) PNG, big-endian samples, filter 0 per row."""

    def chunk(kind, payload):
        return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload))

    height, width = array.shape[:2]
    colour_type = 2 if array.ndim == 3 else 0
    rows = b"".join(b"\0" + array[y].astype(">u2").tobytes() for y in range(height))
    header = struct.pack(">IIBBBBB", width, height, 16, colour_type, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b"")


def _check(image, expected_rgb, atol=1e-6):
    assert image.dtype == np.float32 and image.shape == expected_rgb.shape
    assert image.min() >= 0.0 and image.max() <= 1.0
    np.testing.assert_allclose(image, expected_rgb, atol=atol)


def test_8_bit_grey_rgb_rgba_and_grey_alpha(tmp_path):
    PIL.fromarray(GREY8).save(tmp_path / "l.png")
    _check(read_image(tmp_path / "l.png"), np.repeat(GREY8[..., None], 3, 2) / 255.0)
    PIL.fromarray(RGB8).save(tmp_path / "rgb.png")
    _check(read_image(tmp_path / "rgb.png"), RGB8 / 255.0)
    rgba = np.concatenate([RGB8, np.full((5, 6, 1), 7, np.uint8)], axis=2)
    PIL.fromarray(rgba, "RGBA").save(tmp_path / "rgba.png")
    _check(read_image(tmp_path / "rgba.png"), RGB8 / 255.0)  # alpha dropped, colours unchanged
    PIL.fromarray(np.stack([GREY8, GREY8], 2), "LA").save(tmp_path / "la.png")
    _check(read_image(tmp_path / "la.png"), np.repeat(GREY8[..., None], 3, 2) / 255.0)


def test_palette_and_one_bit(tmp_path):
    palette = np.array([[0, 0, 0], [255, 0, 0], [0, 128, 255], [10, 20, 30]], np.uint8)
    index = RNG.integers(0, 4, size=(5, 6)).astype(np.uint8)
    image = PIL.fromarray(index, "P")
    image.putpalette(palette.ravel().tolist())
    image.save(tmp_path / "p.png")
    _check(read_image(tmp_path / "p.png"), palette[index] / 255.0)
    bits = GREY8 > 128
    PIL.fromarray(bits).save(tmp_path / "1.png")
    assert PIL.open(tmp_path / "1.png").mode == "1"
    _check(read_image(tmp_path / "1.png"), np.repeat(bits[..., None], 3, 2).astype(np.float64))


def test_16_bit_grey_png_uses_all_16_bits(tmp_path):
    (tmp_path / "g16.png").write_bytes(_png16(GREY16))
    assert PIL.open(tmp_path / "g16.png").mode.startswith("I")
    _check(read_image(tmp_path / "g16.png"), np.repeat(GREY16[..., None], 3, 2) / 65535.0)
    np.testing.assert_array_equal(read_mask(tmp_path / "g16.png", 0.5), GREY16 / 65535.0 > 0.5)


def test_16_bit_rgb_png(tmp_path):
    (tmp_path / "rgb16.png").write_bytes(_png16(RGB16))
    # Pillow decodes 48-bit PNGs to 8 bits per channel: values within one 8-bit step
    _check(read_image(tmp_path / "rgb16.png"), RGB16 / 65535.0, atol=1.0 / 255.0 + 1e-6)


@pytest.mark.parametrize("mode", ["I;16", "I;16B"])
def test_16_bit_tiff_modes(tmp_path, mode):
    stored = GREY16.astype("<u2" if mode == "I;16" else ">u2")
    PIL.frombuffer(mode, (6, 5), stored.tobytes(), "raw", mode, 0, 1).save(tmp_path / "g.tif")
    image = PIL.open(tmp_path / "g.tif")
    assert image.mode.startswith("I;16"), image.mode
    _check(read_image(tmp_path / "g.tif"), np.repeat(GREY16[..., None], 3, 2) / 65535.0)


def test_32_bit_integer_holding_16_bit_data(tmp_path):
    PIL.fromarray(GREY16.astype(np.int32)).save(tmp_path / "i.tif")
    assert PIL.open(tmp_path / "i.tif").mode == "I"
    _check(read_image(tmp_path / "i.tif"), np.repeat(GREY16[..., None], 3, 2) / 65535.0)
    PIL.fromarray(np.full((2, 2), 70000, np.int32)).save(tmp_path / "big.tif")
    with pytest.raises(DataFormatError, match=r"big\.tif: 32-bit integer image values must lie in \[0, 65535\]"):
        read_image(tmp_path / "big.tif")


def test_float_tiff(tmp_path):
    values = RNG.uniform(size=(5, 6)).astype(np.float32)
    PIL.fromarray(values).save(tmp_path / "f.tif")
    assert PIL.open(tmp_path / "f.tif").mode == "F"
    _check(read_image(tmp_path / "f.tif"), np.repeat(values[..., None], 3, 2))
    PIL.fromarray(values * 255).save(tmp_path / "f255.tif")
    with pytest.raises(DataFormatError, match=r"float image values must be finite and in \[0, 1\]"):
        read_image(tmp_path / "f255.tif")
    PIL.fromarray(np.full((2, 2), np.nan, np.float32)).save(tmp_path / "nan.tif")
    with pytest.raises(DataFormatError, match="must be finite"):
        read_image(tmp_path / "nan.tif")


def test_cmyk_jpeg(tmp_path):
    PIL.fromarray(RGB8).convert("CMYK").save(tmp_path / "c.jpg", quality=100)
    image = read_image(tmp_path / "c.jpg")
    assert image.dtype == np.float32 and image.shape == (5, 6, 3) and 0 <= image.min() <= image.max() <= 1
