"""COLMAP BINARY model reader: the same model as the TEXT reader, and clear errors for bad files."""

import numpy as np
import pytest

from mvsblocks.io import DataFormatError, read_colmap_model
from mvsblocks.io.colmap_binary import read_cameras_binary, read_colmap_model_binary, read_sparse_model
from tests.apps.reconstruct.scene_helpers import make_scene, write_colmap


@pytest.fixture(scope="module")
def workspaces(tmp_path_factory):
    scene = make_scene(1)
    dist = np.array([0.01, -0.002, 0.0005, 0.0])
    root = tmp_path_factory.mktemp("colmap")
    return [
        write_colmap(scene, root / kind, binary=kind == "bin", model="OPENCV", dist=dist) for kind in ("txt", "bin")
    ]


def test_binary_model_equals_text_model(workspaces):
    text = read_colmap_model(workspaces[0] / "sparse")
    binary = read_colmap_model_binary(workspaces[1] / "sparse")
    assert read_sparse_model(workspaces[1] / "sparse").images.keys() == binary.images.keys()
    for table in ("cameras", "images", "points3d"):
        ours, theirs = getattr(binary, table), getattr(text, table)
        assert ours.keys() == theirs.keys() and ours
        for key in ours:
            for a, b in zip(ours[key], theirs[key]):
                if isinstance(a, np.ndarray):
                    assert a.dtype.kind == b.dtype.kind
                    np.testing.assert_array_equal(a, b)
                else:
                    assert a == b


def test_truncated_and_unknown_model(workspaces, tmp_path):
    data = (workspaces[1] / "sparse" / "cameras.bin").read_bytes()
    (tmp_path / "cameras.bin").write_bytes(data[:-3])
    with pytest.raises(DataFormatError, match=r"cameras\.bin: byte .*ended early"):
        read_cameras_binary(tmp_path / "cameras.bin")
    unknown = bytearray(data)
    unknown[12:16] = (5).to_bytes(4, "little")  # OPENCV_FISHEYE
    (tmp_path / "cameras.bin").write_bytes(bytes(unknown))
    with pytest.raises(DataFormatError, match="unsupported camera model OPENCV_FISHEYE"):
        read_cameras_binary(tmp_path / "cameras.bin")
    (tmp_path / "cameras.bin").write_bytes(data + b"\x00")
    with pytest.raises(DataFormatError, match="unexpected bytes"):
        read_cameras_binary(tmp_path / "cameras.bin")


def test_missing_files_and_references(workspaces, tmp_path):
    with pytest.raises(FileNotFoundError, match="neither cameras.txt nor cameras.bin"):
        read_sparse_model(tmp_path)
    sparse = workspaces[1] / "sparse"
    for name in ("cameras.bin", "images.bin"):
        (tmp_path / name).write_bytes((sparse / name).read_bytes())
    (tmp_path / "points3D.bin").write_bytes((0).to_bytes(8, "little"))
    with pytest.raises(DataFormatError, match="points3D.bin does not define"):
        read_colmap_model_binary(tmp_path)
