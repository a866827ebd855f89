"""COLMAP models: binary image names exactly as stored, and cameras with impossible values refused naming the file.

A name in ``images.bin`` ends at its NUL byte, so trailing spaces and line breaks are part of it (legal in
COLMAP). ``read_images_binary`` returns such names unchanged; ``read_sparse_model``, whose models the library
converts through COLMAP's TEXT format (which cannot hold them), refuses them naming ``images.bin`` and the byte
offset of the name.
"""

from __future__ import annotations

import re
import struct

import numpy as np
import pytest

from mvsblocks.io import DataFormatError, read_cameras_text
from mvsblocks.io.colmap_binary import (
    read_cameras_binary,
    read_colmap_model_binary,
    read_images_binary,
    read_sparse_model,
)

PINHOLE = 1


def _cameras_bin(*cameras) -> bytes:
    data = struct.pack("<Q", len(cameras))
    for camera_id, width, height, params in cameras:
        data += struct.pack("<IiQQ", camera_id, PINHOLE, width, height) + struct.pack("<4d", *params)
    return data


def _images_bin(names) -> tuple[bytes, list[int]]:
    """``images.bin`` with one image per name (camera 7, no points), and the byte offset of each name."""
    data, offsets = struct.pack("<Q", len(names)), []
    for image_id, name in enumerate(names, start=1):
        data += struct.pack("<I7dI", image_id, 1.0, 0, 0, 0, 0.0, 0.0, float(image_id), 7)
        offsets.append(len(data))
        data += name.encode() + b"\x00" + struct.pack("<Q", 0)
    return data, offsets


@pytest.fixture
def model(tmp_path):
    (tmp_path / "cameras.bin").write_bytes(_cameras_bin((7, 64, 48, (50.0, 50.0, 32.0, 24.0))))
    (tmp_path / "points3D.bin").write_bytes(struct.pack("<Q", 0))
    return tmp_path


NAMES = ["plain.png", "trailing space.png ", "two  spaces.png  ", "newline.png\n", "tab.png\t", "cr\r.png"]


def test_binary_names_are_read_exactly_as_stored(model):
    data, _ = _images_bin(NAMES)
    (model / "images.bin").write_bytes(data)
    assert [image.name for image in read_images_binary(model / "images.bin").values()] == NAMES
    assert [image.name for image in read_colmap_model_binary(model).images.values()] == NAMES


@pytest.mark.parametrize("index", range(1, len(NAMES)))
def test_names_a_text_model_cannot_hold_are_refused_naming_images_bin_and_the_byte(model, index):
    data, offsets = _images_bin([NAMES[0], NAMES[index]])
    (model / "images.bin").write_bytes(data)
    expected = f"images.bin: byte {offsets[1]}: image 2: NAME {NAMES[index]!r}"
    with pytest.raises(DataFormatError, match=re.escape(expected)) as error:
        read_sparse_model(model)
    assert error.value.path == model / "images.bin"
    assert "rename" in str(error.value)


def test_a_plain_name_still_reads(model):
    data, _ = _images_bin(["a b/c.png"])  # inner spaces are fine in a TEXT model too
    (model / "images.bin").write_bytes(data)
    assert [image.name for image in read_sparse_model(model).images.values()] == ["a b/c.png"]


GOOD = (50.0, 50.0, 32.0, 24.0)


@pytest.mark.parametrize(
    ("width", "height", "params", "match"),
    [
        (64, 48, (float("nan"), 50.0, 32.0, 24.0), r"the PINHOLE parameters must be finite"),
        (64, 48, (50.0, 50.0, float("inf"), 24.0), r"the PINHOLE parameters must be finite"),
        (64, 48, (-50.0, 50.0, 32.0, 24.0), r"focal length\(s\) must be > 0"),
        (64, 48, (50.0, 0.0, 32.0, 24.0), r"focal length\(s\) must be > 0"),
        (0, 48, GOOD, r"image size 0x48"),
        (64, 0, GOOD, r"image size 64x0"),
        (64, 48, (50.0, 50.0, 1e9, 24.0), r"principal point \(1e\+09, 24\) is outside"),
        (64, 48, (50.0, 50.0, 32.0, -1e6), r"principal point .* is outside"),
        (64, 48, (1e300, 50.0, 32.0, 24.0), r"focal length\(s\) 1e\+300 50 are outside"),
        (64, 48, (1e-9, 50.0, 32.0, 24.0), r"focal length\(s\) 1e-09 50 are outside"),
    ],
)
def test_impossible_cameras_are_refused_naming_the_file_and_the_camera(tmp_path, width, height, params, match):
    path = tmp_path / "cameras.bin"
    path.write_bytes(_cameras_bin((3, 64, 48, GOOD), (7, width, height, params)))
    with pytest.raises(DataFormatError, match=rf"cameras\.bin: byte \d+: camera 7: .*{match}") as error:
        read_cameras_binary(path)
    assert error.value.path == path
    text = tmp_path / "cameras.txt"
    text.write_text(f"# c\n3 PINHOLE 64 48 {' '.join(map(repr, GOOD))}\n7 PINHOLE {width} {height} "
                    + " ".join(repr(float(p)) for p in params) + "\n")  # fmt: skip
    if width and height:  # (a zero size is refused as WIDTH/HEIGHT out of range, as before)
        with pytest.raises(DataFormatError, match=rf"cameras\.txt: line 3: {match}.*\(camera 7\)") as error:
            read_cameras_text(text)
        assert error.value.path == text


def test_sane_cameras_still_read(tmp_path):
    path = tmp_path / "cameras.bin"
    wide = (8.0, 8.0, -20.0, 70.0)  # a short focal length, a principal point off the image: still a camera
    path.write_bytes(_cameras_bin((7, 64, 48, GOOD), (8, 64, 48, wide)))
    cameras = read_cameras_binary(path)
    np.testing.assert_array_equal(cameras[8].params, wide)
