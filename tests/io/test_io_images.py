"""Image and mask IO through Pillow."""

import sys

import numpy as np
import pytest

from mvsblocks.io import read_image, read_mask, write_image, write_mask

PIL = pytest.importorskip("PIL.Image")


def test_png_round_trip_is_exact_on_8_bit_values(tmp_path):
    rng = np.random.default_rng(0)
    array = rng.integers(0, 256, size=(6, 5, 3)).astype(np.float32) / 255.0
    write_image(tmp_path / "a.png", array)
    out = read_image(tmp_path / "a.png")
    assert out.shape == (6, 5, 3) and out.dtype == np.float32
    np.testing.assert_array_equal(out, array)


def test_float_is_rounded_and_clipped(tmp_path):
    write_image(tmp_path / "a.png", np.array([[[-0.2, 0.5, 1.7]]]))
    np.testing.assert_array_equal(
        read_image(tmp_path / "a.png")[0, 0], np.array([0, 128, 255], np.float32) / np.float32(255)
    )


def test_jpeg_round_trip_is_close(tmp_path):
    array = np.tile(np.linspace(0.2, 0.8, 16, dtype=np.float32)[None, :, None], (16, 1, 3))
    write_image(tmp_path / "a.jpg", array)
    assert np.abs(read_image(tmp_path / "a.jpg") - array).max() < 0.03


def test_grey_and_16_bit_inputs_become_rgb(tmp_path):
    PIL.fromarray(np.full((3, 4), 51, np.uint8)).save(tmp_path / "grey.png")
    grey = read_image(tmp_path / "grey.png")
    assert grey.shape == (3, 4, 3) and np.allclose(grey, 0.2)
    PIL.fromarray(np.full((3, 4), 65535, np.uint16)).save(tmp_path / "deep.png")
    assert np.allclose(read_image(tmp_path / "deep.png"), 1.0)


def test_mask_round_trip(tmp_path):
    mask = np.zeros((4, 6), bool)
    mask[1:3, 2:5] = True
    write_mask(tmp_path / "m.png", mask)
    np.testing.assert_array_equal(read_mask(tmp_path / "m.png"), mask)


def test_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"missing\.png"):
        read_image(tmp_path / "missing.png")
    (tmp_path / "junk.png").write_bytes(b"not an image")
    with pytest.raises(ValueError, match=r"junk\.png: not a readable image"):
        read_image(tmp_path / "junk.png")
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        write_image(tmp_path / "b.png", np.zeros((2, 2, 4)))
    with pytest.raises(ValueError, match="unknown image suffix"):
        write_image(tmp_path / "b.nope", np.zeros((2, 2, 3)))
    write_image(tmp_path / "c.png", np.zeros((2, 2, 3)))
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_image(tmp_path / "c.png", np.ones((2, 2, 3)))
    write_image(tmp_path / "c.png", np.ones((2, 2, 3)), overwrite=True)
    assert read_image(tmp_path / "c.png").min() == 1.0


def test_missing_pillow_gives_the_pip_command(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "PIL", None)
    with pytest.raises(ImportError, match="pip install pillow"):
        read_image(tmp_path / "a.png")
