"""PFM reading/writing: byte order, bottom-up rows, tolerant headers, errors."""

import struct

import numpy as np
import pytest

from mvsblocks.io import read_pfm, write_pfm

TOP_DOWN = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], dtype=np.float32)  # H=2, W=3


def _grey_bytes(header: bytes, endian: str) -> bytes:
    # PFM stores the bottom image row first.
    return header + struct.pack(f"{endian}6f", 4.0, 5.0, 6.0, 1.0, 2.0, 3.0)


@pytest.mark.parametrize(("scale", "endian"), [(b"-1.0", "<"), (b"1.0", ">")])
def test_hand_written_grey_file_is_read_top_down(tmp_path, scale, endian):
    path = tmp_path / "grey.pfm"
    path.write_bytes(_grey_bytes(b"Pf\n3 2\n" + scale + b"\n", endian))
    out = read_pfm(path)
    assert out.dtype == np.float32 and out.shape == (2, 3)
    np.testing.assert_array_equal(out, TOP_DOWN)


def test_hand_written_colour_file():
    rgb_bottom = [(10.0, 11.0, 12.0), (13.0, 14.0, 15.0)]  # W=2, H=2, bottom row
    rgb_top = [(0.0, 1.0, 2.0), (3.0, 4.0, 5.0)]
    data = b"PF\n2 2\n-1\n" + struct.pack("<12f", *[c for px in rgb_bottom + rgb_top for c in px])
    import tempfile
    from pathlib import Path

    path = Path(tempfile.mkdtemp()) / "colour.pfm"
    path.write_bytes(data)
    out = read_pfm(path)
    assert out.shape == (2, 2, 3)
    np.testing.assert_array_equal(out[0], np.array(rgb_top, np.float32))
    np.testing.assert_array_equal(out[1], np.array(rgb_bottom, np.float32))


def test_write_produces_the_hand_written_bytes(tmp_path):
    write_pfm(tmp_path / "le.pfm", TOP_DOWN)
    write_pfm(tmp_path / "be.pfm", TOP_DOWN, little_endian=False)
    assert (tmp_path / "le.pfm").read_bytes() == _grey_bytes(b"Pf\n3 2\n-1.0\n", "<")
    assert (tmp_path / "be.pfm").read_bytes() == _grey_bytes(b"Pf\n3 2\n1.0\n", ">")


@pytest.mark.parametrize("little_endian", [True, False])
@pytest.mark.parametrize("shape", [(5, 7), (5, 7, 3), (1, 1)])
def test_round_trip(tmp_path, little_endian, shape):
    rng = np.random.default_rng(0)
    array = rng.normal(size=shape).astype(np.float32)
    array.flat[0] = np.inf
    path = tmp_path / "x.pfm"
    write_pfm(path, array, little_endian=little_endian)
    out = read_pfm(path)
    assert out.dtype == np.float32 and out.dtype.isnative
    np.testing.assert_array_equal(out, array)


def test_round_trip_float64_and_hw1(tmp_path):
    array = np.linspace(0, 1, 12).reshape(3, 4, 1)
    write_pfm(tmp_path / "x.pfm", array)
    np.testing.assert_allclose(read_pfm(tmp_path / "x.pfm"), array[..., 0].astype(np.float32))


@pytest.mark.parametrize(
    "header",
    [
        b"Pf   \n\n  3\t 2 \n   -1.0\n",  # extra spaces, tabs and blank lines
        b"Pf 3 2 -1.0\n",  # everything on one line
        b"Pf\r\n3 2\r\n-1.0\r\n",  # Windows line endings
        b"Pf\n# made by a tool\n3 2\n-1.0\n",  # a (non-standard) comment line
        b"Pf\n3 2\n-1.0 ",  # a space instead of the final newline
    ],
)
def test_tolerant_header(tmp_path, header):
    path = tmp_path / "h.pfm"
    path.write_bytes(_grey_bytes(header, "<"))
    np.testing.assert_array_equal(read_pfm(path), TOP_DOWN)


def test_missing_file_names_the_path(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nope\.pfm"):
        read_pfm(tmp_path / "nope.pfm")


def test_bad_magic(tmp_path):
    path = tmp_path / "bad.pfm"
    path.write_bytes(b"P6\n3 2\n255\n" + bytes(18))
    with pytest.raises(ValueError, match=r"bad\.pfm: line 1: expected PFM magic"):
        read_pfm(path)


def test_bad_width_names_the_line(tmp_path):
    path = tmp_path / "bad.pfm"
    path.write_bytes(b"Pf\nthree 2\n-1\n" + bytes(24))
    with pytest.raises(ValueError, match="line 2: expected an integer width"):
        read_pfm(path)


def test_zero_scale_and_truncated_data(tmp_path):
    path = tmp_path / "bad.pfm"
    path.write_bytes(b"Pf\n3 2\n0\n" + bytes(24))
    with pytest.raises(ValueError, match="line 3: scale must be"):
        read_pfm(path)
    path.write_bytes(b"Pf\n3 2\n-1\n" + bytes(20))
    with pytest.raises(ValueError, match="expected 24 bytes"):
        read_pfm(path)


def test_write_refuses_to_overwrite_and_bad_shapes(tmp_path):
    path = tmp_path / "x.pfm"
    write_pfm(path, np.zeros((2, 2)))
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_pfm(path, np.ones((2, 2)))
    write_pfm(path, np.ones((2, 2)), overwrite=True)
    assert read_pfm(path).sum() == 4
    with pytest.raises(ValueError, match=r"\(H, W\), \(H, W, 1\) or \(H, W, 3\)"):
        write_pfm(tmp_path / "y.pfm", np.zeros((2, 2, 2)))


def test_write_accepts_torch(tmp_path):
    torch = pytest.importorskip("torch")
    write_pfm(tmp_path / "t.pfm", torch.arange(6.0, requires_grad=True).reshape(2, 3))
    np.testing.assert_array_equal(read_pfm(tmp_path / "t.pfm"), np.arange(6.0).reshape(2, 3))
