"""Every reader raises the one documented error, DataFormatError (a ValueError), for malformed input.

Per reader: every truncation and seeded byte flips of a small valid file (the reader either returns a
well-formed result or raises DataFormatError, never another exception, never a hang), then one case
per malformed category (overflow, non-UTF-8, non-finite, out of range, duplicates, bad counts).
"""

import contextlib
import signal
import struct
import tracemalloc
import zlib

import numpy as np
import pytest

from mvsblocks.data.mvs_samples import resolve_scans
from mvsblocks.io import (
    CamFile,
    DataFormatError,
    read_cam,
    read_cameras_text,
    read_image,
    read_image_size,
    read_images_text,
    read_mask,
    read_pair,
    read_pfm,
    read_points3d_text,
    write_cam,
    write_image,
    write_pair,
    write_pfm,
)

pytest.importorskip("PIL.Image")


@contextlib.contextmanager
def _deadline(seconds=5.0):
    """Fail (instead of hanging) if the block runs longer than ``seconds``."""

    def _alarm(signum, frame):
        raise TimeoutError(f"reader ran longer than {seconds} s")

    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _read_or_format_error(reader, path):
    """The result of ``reader(path)``, or None when it raised DataFormatError; anything else fails."""
    try:
        with _deadline():
            return reader(path)
    except DataFormatError as error:
        assert error.path == path and str(path) in str(error)
        return None


def _mutations(data: bytes, flips=40, seed=0):
    """Every truncation (all of them for small files) and seeded single-byte flips."""
    step = max(1, len(data) // 200)
    for end in range(0, len(data), step):
        yield data[:end]
    rng = np.random.default_rng(seed)
    for _ in range(flips):
        mutated = bytearray(data)
        mutated[rng.integers(len(data))] = int(rng.integers(256))
        yield bytes(mutated)


def _fuzz(tmp_path, name, data, reader, check):
    path = tmp_path / name
    for mutated in _mutations(data):
        path.write_bytes(mutated)
        result = _read_or_format_error(reader, path)
        if result is not None:
            check(result)


def _expect(tmp_path, name, data, reader, match):
    path = tmp_path / name
    path.write_bytes(data if isinstance(data, bytes) else data.encode("utf-8"))
    with _deadline(), pytest.raises(DataFormatError, match=match) as info:
        reader(path)
    assert isinstance(info.value, ValueError) and info.value.path == path
    return info.value


# ------------------------------------------------------------------ PFM


def test_pfm_fuzz(tmp_path):
    write_pfm(tmp_path / "ok.pfm", np.arange(12, dtype=np.float32).reshape(3, 4))
    data = (tmp_path / "ok.pfm").read_bytes()

    def check(result):
        assert result.dtype == np.float32 and result.ndim in (2, 3)

    _fuzz(tmp_path, "f.pfm", data, read_pfm, check)


@pytest.mark.parametrize(
    ("header", "match"),
    [
        (b"Pf\n99999999999 99999999999\n-1\n", "width and height must be in"),
        (b"Pf\n1000000 1000000\n-1\n", r"expected 4000000000000 bytes of pixel data"),
        (b"Pf\n" + b"9" * 5000 + b" 2\n-1\n", "expected an integer width"),
        (b"Pf\n-3 2\n-1\n", "width and height must be"),
        (b"Pf\n3 2\nnan\n", "scale must be a non-zero finite"),
        (b"Pf\n3 2\n1e999\n", "scale must be a non-zero finite"),
        (b"Pf\n3_0 2\n-1\n", "expected an integer width"),
        (b"Pf\n\xff\xfe 2\n-1\n", "expected an integer width"),
        (b"P6\n3 2\n-1\n", "expected PFM magic"),
        (b"Pf\n3", "truncated PFM header"),
    ],
)
def test_pfm_malformed_headers_never_allocate(tmp_path, header, match):
    tracemalloc.start()
    try:
        error = _expect(tmp_path, "bad.pfm", header + b"\0" * 16, read_pfm, match)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2**20, f"the reader allocated {peak} bytes for a header it refuses"
    assert "line" not in match or error.line is not None


# ------------------------------------------------------------------ cam.txt

E = np.array([[1.0, 0, 0, 0.5], [0, 1, 0, -2], [0, 0, 1, 3], [0, 0, 0, 1]])
K = np.array([[100.0, 0, 31.5], [0, 100, 15.5], [0, 0, 1]])


def _cam_text(tmp_path, **changes):
    cam = CamFile(E, K, 425.0, 2.5, 192, 905.0)._replace(**changes)
    write_cam(tmp_path / "ok_cam.txt", cam, overwrite=True)
    return (tmp_path / "ok_cam.txt").read_text()


def test_cam_fuzz(tmp_path):
    def check(cam):
        assert cam.extrinsic.shape == (4, 4) and np.isfinite(cam.extrinsic).all()
        assert cam.depth_min > 0 and cam.depth_interval > 0

    _fuzz(tmp_path, "f_cam.txt", _cam_text(tmp_path).encode(), read_cam, check)


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("0.5", "nan", r"line 2: the extrinsic row must be finite"),
        ("-2.0", "inf", r"line 3: the extrinsic row must be finite"),
        ("3.0", "1e999", r"line 4: the extrinsic row must be finite"),
        ("31.5", "3x", r"line 8: expected 3 numbers for the intrinsic row"),
        ("100.0 0.0 31.5", "-100.0 0.0 31.5", r"line 8: the intrinsic must be"),
        ("0.0 0.0 1.0\n\n425", "0.0 0.5 1.0\n\n425", r"line 10: the intrinsic must be"),
        ("0.0 0.0 0.0 1.0", "0.0 0.0 1.0 1.0", r"line 5: the extrinsic's last row must be"),
        ("425.0 2.5", "-425.0 2.5", r"line 12: depth_min and depth_interval must be > 0"),
        ("425.0 2.5", "425.0 0.0", r"line 12: depth_min and depth_interval must be > 0"),
        ("192", "1e300", r"line 12: depth_num must be a positive integer"),
        ("192", "0", r"line 12: depth_num must be a positive integer"),
        ("905.0", "400.0", r"line 12: depth_max 400.0 must be > depth_min"),
        ("425.0 2.5 192 905.0", "425.0 2.5 192 905.0 7", r"line 12: expected 2 or 3 or 4 numbers"),
        ("intrinsic", "intr\x00insic", r"line 7: NUL character"),
    ],
)
def test_cam_malformed(tmp_path, old, new, match):
    text = _cam_text(tmp_path)
    assert old in text
    _expect(tmp_path, "bad_cam.txt", text.replace(old, new, 1), read_cam, match)


def test_cam_not_utf8_names_the_line(tmp_path):
    data = _cam_text(tmp_path).encode().replace(b"intrinsic", b"intr\xe9nsic")
    error = _expect(tmp_path, "bad_cam.txt", data, read_cam, r"line 7: not UTF-8")
    assert error.line == 7


def test_cam_empty_and_truncated(tmp_path):
    _expect(tmp_path, "bad_cam.txt", "", read_cam, "file ended early")
    _expect(tmp_path, "bad_cam.txt", _cam_text(tmp_path)[:40], read_cam, r"line \d+: expected 4 numbers|ended early")


# ------------------------------------------------------------------ pair.txt

PAIR = "3\n0\n2 1 10.5 2 3.25\n1\n2 0 10.5 2 1.0\n2\n1 0 3.25\n"


def test_pair_fuzz(tmp_path):
    def check(pairs):
        assert all(ref not in entry.src_views for ref, entry in zip((p.ref_view for p in pairs), pairs))

    _fuzz(tmp_path, "pair.txt", PAIR.encode(), read_pair, check)


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("2 1 10.5 2 3.25", "2 1.5 10.5 2 3.25", r"line 3: expected an integer source view id, got '1.5'"),
        ("2 1 10.5 2 3.25", "2 1.0 10.5 2 3.25", r"line 3: expected an integer source view id"),
        ("\n1\n", "\n99999999999999999999999\n", r"line 4: expected an integer reference view id"),
        ("3\n0", "99999999999999\n0", r"line 1: number of views 99999999999999 is out of range"),
        ("2 1 10.5 2 3.25", "2 0 10.5 2 3.25", r"line 3: source view 0 of reference 0 is paired with itself"),
        ("2 1 10.5 2 3.25", "2 1 10.5 1 3.25", r"line 3: source view 1 of reference 0 is listed twice"),
        ("2 1 10.5 2 3.25", "2 1 nan 2 3.25", r"line 3: score must be finite"),
        ("2 1 10.5 2 3.25", "2 1 inf 2 3.25", r"line 3: score must be finite"),
        ("2 1 10.5 2 3.25", "-1 1 10.5 2 3.25", r"line 3: number of source views -1 must be >= 0"),
        ("2 1 10.5 2 3.25", "3 1 10.5 2 3.25", r"line 3: expected 'num_src' followed by 3"),
        ("3\n", "2\n", r"declares 2 views but the file lists 3"),
        ("\n2\n1 0 3.25\n", "\n-2\n1 0 3.25\n", r"line 6: reference view id -2 is out of range \[0, 3\)"),
    ],
)
def test_pair_malformed(tmp_path, old, new, match):
    assert old in PAIR
    _expect(tmp_path, "pair.txt", PAIR.replace(old, new, 1), read_pair, match)


def test_pair_not_utf8(tmp_path):
    _expect(tmp_path, "pair.txt", PAIR.encode().replace(b"10.5", b"1\xff.5", 1), read_pair, r"line 3: not UTF-8")


def test_writers_refuse_what_readers_refuse(tmp_path):
    with pytest.raises(ValueError, match="must be distinct views other than 0"):
        write_pair(tmp_path / "p.txt", [(0, [(0, 1.0)]), (1, [])])
    with pytest.raises(ValueError, match="scores of view 0 must be finite"):
        write_pair(tmp_path / "p.txt", [(0, [(1, float("nan"))]), (1, [])])
    with pytest.raises(ValueError, match="must be finite and > 0"):
        write_cam(tmp_path / "c.txt", CamFile(E, K, 0.0, 2.5))
    with pytest.raises(ValueError, match="must be finite"):
        write_cam(tmp_path / "c.txt", CamFile(E * np.nan, K, 1.0, 2.5))
    assert not list(tmp_path.iterdir())


# ------------------------------------------------------------------ images


def _png(width, height, rows: bytes, bit_depth=8, colour_type=2) -> bytes:
    """A PNG from raw filtered rows: the oracle encoder for the hand-made cases."""

    def chunk(kind, payload):
        return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload))

    header = struct.pack(">IIBBBBB", width, height, bit_depth, colour_type, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b"")


def test_image_fuzz(tmp_path):
    rng = np.random.default_rng(0)
    write_image(tmp_path / "ok.png", rng.uniform(size=(6, 5, 3)))
    data = (tmp_path / "ok.png").read_bytes()

    def check(image):
        assert image.dtype == np.float32 and image.shape[2] == 3 and 0 <= image.min() <= image.max() <= 1

    _fuzz(tmp_path, "f.png", data, read_image, check)
    write_image(tmp_path / "ok.jpg", rng.uniform(size=(8, 8, 3)))
    _fuzz(tmp_path, "f.jpg", (tmp_path / "ok.jpg").read_bytes(), read_image, check)


@pytest.mark.parametrize("size", [(9000, 8000), (100_000, 100_000)])  # over our limit; over Pillow's too
def test_image_decompression_bomb_is_refused_before_decoding(tmp_path, size):
    # a tiny PNG whose header claims 72 megapixels or 10 gigapixels
    bomb = _png(*size, b"\0" * 4)
    tracemalloc.start()
    try:
        _expect(tmp_path, "bomb.png", bomb, read_image, r"refused as a decompression bomb")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2**24
    _expect(tmp_path, "bomb.png", bomb, read_mask, "decompression bomb")
    _expect(tmp_path, "bomb.png", bomb, read_image_size, "decompression bomb")


@pytest.mark.parametrize(
    ("data", "match"),
    [
        (b"", "not a readable image"),
        (b"not an image at all", "not a readable image"),
        (_png(2, 2, b"\0" * 14)[:-20], "not a readable image"),  # IDAT checksum and IEND cut off
        (_png(2, 2, b"\0" * 14)[:-12], "not a readable image"),  # IEND cut off
        (_png(2, 2, b"\0" * 14).replace(b"IHDR", b"IHDr"), "not a readable image"),
    ],
)
def test_image_malformed(tmp_path, data, match):
    _expect(tmp_path, "bad.png", data, read_image, match)


# ------------------------------------------------------------------ COLMAP text

CAMERAS = "# comment\n1 PINHOLE 96 64 60.0 61.0 48.0 32.0\n2 SIMPLE_RADIAL 96 64 60.0 48.0 32.0 0.0\n"
IMAGES = "# c\n7 1 0 0 0 1.0 2.0 3.0 1 a.jpg\n10.5 20.25 100 30.0 40.0 -1\n3 1 0 0 0 0 0 0 2 sub/b.png\n\n"
POINTS = "# c\n100 0.5 -0.25 9.0 255 128 0 0.75 7 0 3 4\n"


@pytest.mark.parametrize(
    ("reader", "text"), [(read_cameras_text, CAMERAS), (read_images_text, IMAGES), (read_points3d_text, POINTS)]
)
def test_colmap_fuzz(tmp_path, reader, text):
    def check(table):
        assert isinstance(table, dict)

    _fuzz(tmp_path, "model.txt", text.encode(), reader, check)


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("1 PINHOLE", "1.5 PINHOLE", r"line 2: expected an integer CAMERA_ID, got '1.5'"),
        ("1 PINHOLE", "99999999999999999999 PINHOLE", r"line 2: expected an integer CAMERA_ID"),
        ("1 PINHOLE", "4294967296 PINHOLE", r"line 2: CAMERA_ID 4294967296 is out of range"),
        ("2 SIMPLE_RADIAL", "1 SIMPLE_RADIAL", r"line 3: CAMERA_ID 1 is listed twice"),
        ("96 64 60.0 61.0", "0 64 60.0 61.0", r"line 2: WIDTH 0 is out of range"),
        ("96 64 60.0 61.0", "96 64 -60.0 61.0", r"line 2: focal length\(s\) must be > 0"),
        ("48.0 32.0\n", "nan 32.0\n", r"line 2: the PINHOLE parameters must be finite"),
        ("60.0 48.0 32.0 0.0", "60.0 48.0 32.0 inf", r"line 3: the SIMPLE_RADIAL parameters must be finite"),
    ],
)
def test_colmap_cameras_malformed(tmp_path, old, new, match):
    assert old in CAMERAS
    _expect(tmp_path, "cameras.txt", CAMERAS.replace(old, new, 1), read_cameras_text, match)


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("3 1 0 0 0", "7 1 0 0 0", r"line 4: IMAGE_ID 7 is listed twice"),
        ("7 1 0 0 0 1.0", "7 nan 0 0 0 1.0", r"line 2: the quaternion must be finite"),
        ("7 1 0 0 0 1.0", "7 0 0 0 0 1.0", r"line 2: the quaternion must be non-zero"),
        ("1.0 2.0 3.0 1 a.jpg", "1.0 1e999 3.0 1 a.jpg", r"line 2: the translation must be finite"),
        ("1 a.jpg", "1.5 a.jpg", r"line 2: expected an integer CAMERA_ID"),
        ("40.0 -1", "40.0 -1.5", r"line 3: expected an integer POINT3D_ID"),
        ("40.0 -1", "40.0 -2", r"line 3: POINT3D_ID -2 must be >= -1"),
        ("30.0 40.0 -1", "nan 40.0 -1", r"line 3: X Y must be finite"),
        ("30.0 40.0 -1", "40.0 -1", r"line 3: expected 'X Y POINT3D_ID' triples"),
        ("a.jpg", "../a.jpg", r"line 2: image NAME '../a.jpg' must stay inside its folder"),
        ("a.jpg", "/etc/passwd", r"line 2: image NAME '/etc/passwd' must be a relative path"),
        ("a.jpg", "C:\\x\\a.jpg", r"line 2: image NAME .* must be a relative path"),
        ("a.jpg", "sub\\..\\..\\a.jpg", r"line 2: image NAME .* '\.\.' component"),
        ("sub/b.png", "a.jpg", r"line 4: image NAME 'a.jpg' is listed twice"),
        ("1 0 0 0 1.0", "1 0 0", r"line 2: expected 'IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME'"),
    ],
)
def test_colmap_images_malformed(tmp_path, old, new, match):
    assert old in IMAGES
    _expect(tmp_path, "images.txt", IMAGES.replace(old, new, 1), read_images_text, match)


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("255 128 0", "256 128 0", r"line 2: colour R G B 256 is out of range \[0, 256\)"),
        ("255 128 0", "255 -1 0", r"line 2: colour R G B -1 is out of range"),
        ("255 128 0", "255 12.5 0", r"line 2: expected an integer colour R G B"),
        ("0.5 -0.25 9.0", "0.5 nan 9.0", r"line 2: XYZ must be finite"),
        ("0.75 7", "inf 7", r"line 2: ERROR must be finite"),
        ("7 0 3 4", "7 0 3 4.5", r"line 2: expected an integer track entry"),
        ("7 0 3 4", "7 0 3", r"line 2: expected 'POINT3D_ID X Y Z R G B ERROR"),
        ("100 0.5", "1e3 0.5", r"line 2: expected an integer POINT3D_ID"),
    ],
)
def test_colmap_points_malformed(tmp_path, old, new, match):
    assert old in POINTS
    _expect(tmp_path, "points3D.txt", POINTS.replace(old, new, 1), read_points3d_text, match)


def test_colmap_duplicate_point_and_non_utf8(tmp_path):
    line = POINTS.splitlines()[1]
    _expect(
        tmp_path, "points3D.txt", POINTS + line + "\n", read_points3d_text, r"line 3: POINT3D_ID 100 is listed twice"
    )
    _expect(tmp_path, "cameras.txt", CAMERAS.encode() + b"\xc3\x28\n", read_cameras_text, r"line 4: not UTF-8")


# ------------------------------------------------------------------ scan list files


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("scan1\n../etc\n", r"line 2: scan name '\.\./etc' must stay inside its folder"),
        ("scan1\n/abs\n", r"line 2: scan name '/abs' must be a relative path"),
        ("a/b\n", r"line 1: scan name 'a/b' must be a single folder name"),
        ("# header\n\nscan1\nscan1  # again\n", r"line 4: scan 'scan1' is listed twice"),
        ("# only a comment\n", "the scan list names no scans"),
        (".hidden\n", r"line 1: scan name '\.hidden' must not start with '\.'"),
    ],
)
def test_list_file_malformed(tmp_path, text, match):
    _expect(tmp_path, "list.txt", text, lambda p: resolve_scans(tmp_path, "eval", p), match)


def test_list_file_not_utf8_and_nul(tmp_path):
    reader = lambda p: resolve_scans(tmp_path, "eval", p)  # noqa: E731
    _expect(tmp_path, "list.txt", b"scan1\nsc\xffan2\n", reader, r"line 2: not UTF-8")
    _expect(tmp_path, "list.txt", b"scan1\nsc\x00an2\n", reader, r"line 2: NUL character")
    _fuzz(tmp_path, "list.txt", b"scan1\nscan2 # c\nscan3\n", reader, lambda names: names)


def test_error_pickles_with_its_attributes():
    import pickle

    error = pickle.loads(pickle.dumps(DataFormatError("a/pair.txt", "bad", line=3)))
    assert (str(error), error.line, error.reason, error.path.name) == ("a/pair.txt: line 3: bad", 3, "bad", "pair.txt")
