"""write_ply / read_ply: the exact header, round trips with plyfile, atomic writes, refused files."""

from __future__ import annotations

import os

import numpy as np
import plyfile
import pytest
import torch

from mvsblocks.io import DataFormatError, PointCloud, empty_cloud, read_ply, write_ply


def cloud(n: int = 50, normals: bool = False) -> PointCloud:
    gen = torch.Generator().manual_seed(n)
    normal = torch.nn.functional.normalize(torch.randn(n, 3, generator=gen), dim=-1) if normals else None
    colors = torch.randint(0, 256, (n, 3), generator=gen, dtype=torch.uint8)
    return PointCloud(torch.randn(n, 3, generator=gen) * 100, colors, normal)


def header_of(path) -> str:
    raw = path.read_bytes()
    return raw[: raw.index(b"end_header\n") + len(b"end_header\n")].decode("ascii")


@pytest.mark.parametrize("normals", [False, True])
def test_header_follows_the_spec_exactly(tmp_path, normals):
    path = write_ply(tmp_path / "c.ply", cloud(7, normals))
    properties = ["x", "y", "z"] + (["nx", "ny", "nz"] if normals else [])
    expected = (
        "ply\nformat binary_little_endian 1.0\ncomment written by mvsblocks\nelement vertex 7\n"
        + "".join(f"property float {p}\n" for p in properties)
        + "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    assert header_of(path) == expected
    assert path.stat().st_size == len(expected) + 7 * (4 * len(properties) + 3)


@pytest.mark.parametrize("normals", [False, True])
def test_round_trip_ours_and_plyfile(tmp_path, normals):
    original = cloud(50, normals)
    path = write_ply(tmp_path / "c.ply", original)
    back = read_ply(path)
    assert back.points.equal(original.points) and back.colors.equal(original.colors)
    assert (back.normals is None) if not normals else back.normals.equal(original.normals)
    vertex = plyfile.PlyData.read(str(path))["vertex"]
    assert vertex.count == 50
    assert np.array_equal(np.stack([vertex[n] for n in "xyz"], -1), original.points.numpy())
    assert np.array_equal(np.stack([vertex[n] for n in ("red", "green", "blue")], -1), original.colors.numpy())
    assert vertex["red"].dtype == np.uint8 and vertex["x"].dtype == np.float32


@pytest.mark.parametrize("text", [False, True])
def test_reads_files_written_by_plyfile(tmp_path, text):
    original = cloud(20, normals=True)
    fields = [(n, "f4") for n in ("x", "y", "z", "nx", "ny", "nz")] + [(n, "u1") for n in ("red", "green", "blue")]
    data = np.empty(20, dtype=fields)
    for k, n in enumerate("xyz"):
        data[n] = original.points[:, k].numpy()
        data["n" + n] = original.normals[:, k].numpy()
    for k, n in enumerate(("red", "green", "blue")):
        data[n] = original.colors[:, k].numpy()
    faces = np.array([([0, 1, 2],)], dtype=[("vertex_indices", "i4", (3,))])
    elements = [plyfile.PlyElement.describe(data, "vertex"), plyfile.PlyElement.describe(faces, "face")]
    path = tmp_path / "other.ply"
    plyfile.PlyData(elements, text=text, byte_order=">").write(str(path))
    back = read_ply(path)
    assert back.colors.equal(original.colors) and back.normals.shape == (20, 3)
    tol = 1e-4 if text else 0.0
    assert torch.allclose(back.points, original.points, atol=tol * 100) and torch.allclose(
        back.normals, original.normals, atol=tol
    )


def test_empty_cloud_gives_a_valid_empty_ply(tmp_path):
    path = write_ply(tmp_path / "empty.ply", empty_cloud())
    assert "element vertex 0\n" in header_of(path) and path.read_bytes().endswith(b"end_header\n")
    assert plyfile.PlyData.read(str(path))["vertex"].count == 0
    back = read_ply(path)
    assert back.points.shape == (0, 3) and back.colors.shape == (0, 3) and back.colors.dtype == torch.uint8


def test_never_overwrites_without_permission(tmp_path):
    path = write_ply(tmp_path / "c.ply", cloud(5))
    before = path.read_bytes()
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_ply(path, cloud(6))
    assert path.read_bytes() == before
    write_ply(path, cloud(6), overwrite=True)
    assert read_ply(path).points.shape == (6, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.ply"]  # no temporary left behind


def test_a_failed_write_leaves_no_file(tmp_path, monkeypatch):
    def broken(fd):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", broken)
    with pytest.raises(OSError, match="disk full"):
        write_ply(tmp_path / "c.ply", cloud(5))
    assert list(tmp_path.iterdir()) == []
    monkeypatch.undo()
    with pytest.raises(ValueError, match="finite"):
        write_ply(
            tmp_path / "nan.ply", PointCloud(torch.full((2, 3), float("nan")), torch.zeros(2, 3, dtype=torch.uint8))
        )
    with pytest.raises(TypeError, match="uint8"):
        write_ply(tmp_path / "f.ply", PointCloud(torch.zeros(2, 3), torch.zeros(2, 3)))
    with pytest.raises(ValueError, match="cloud.colors"):
        write_ply(tmp_path / "f.ply", PointCloud(torch.zeros(2, 3), torch.zeros(3, 3, dtype=torch.uint8)))
    assert list(tmp_path.iterdir()) == []


HEADER = b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n"


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"PNG\x00", "not a PLY file"),
        (b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\n", "not a PLY file"),
        (b"ply\nformat binary_little_endian 2.0\nelement vertex 0\nproperty float x\nend_header\n", "line 2"),
        (b"ply\nelement vertex 0\nproperty float x\nend_header\n", "no valid 'format'"),
        (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty half x\nend_header\n1\n", "line 4"),
        (b"ply\nformat binary_little_endian 1.0\nelement face 0\nend_header\n", "must be 'vertex'"),
        (b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float y\nend_header\n"
         b"\x00\x00\x00\x00", "no x, z"),
        (b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
         b"property float z\nend_header\n" + bytes(12), "truncated"),
        (b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n"
         b"end_header\n1 2 3\n", "truncated"),
        # parse errors of the values and of the header's properties
        (HEADER + b"1 2 3\n4 abc 6\n", r"bad.ply: vertex 1: 'abc' is not a number"),
        (HEADER.replace(b"property float y", b"property float x"), r"bad.ply: .*property 'x' occurs more than once"),
        (HEADER.replace(b"format ascii", b"format binary_little_endian").replace(b"float y", b"float x") + bytes(24),
         r"bad.ply: .*property 'x' occurs more than once"),
        (HEADER.replace(b"float z", b"uchar z") + b"1 2 3\n4 5 300\n", r"bad.ply: vertex 1: 300 does not fit"),
    ],
)  # fmt: skip
def test_malformed_files_are_refused_naming_the_file(tmp_path, content, match):
    path = tmp_path / "bad.ply"
    path.write_bytes(content)
    with pytest.raises(DataFormatError, match=match) as error:  # a ValueError
        read_ply(path)
    assert error.value.path == path and str(path) in str(error.value)


def test_truncating_a_written_file_is_detected(tmp_path):
    path = write_ply(tmp_path / "c.ply", cloud(10))
    path.write_bytes(path.read_bytes()[:-5])
    with pytest.raises(ValueError, match="truncated"):
        read_ply(path)


def test_a_written_ply_gets_the_mode_of_an_ordinary_file(tmp_path):
    cloud = PointCloud(torch.rand(5, 3), torch.zeros(5, 3, dtype=torch.uint8))
    path = write_ply(tmp_path / "cloud.ply", cloud)
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    assert (path.stat().st_mode & 0o777) == (plain.stat().st_mode & 0o777)
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


def test_ascii_values_read_back_exactly(tmp_path):
    path = tmp_path / "ok.ply"
    path.write_bytes(HEADER + b"1.5 -2 3e2\n4 5 6\n")
    assert read_ply(path).points.tolist() == [[1.5, -2.0, 300.0], [4.0, 5.0, 6.0]]
