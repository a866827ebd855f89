"""Input detection and the errors for bad reconstruction inputs (each names the file or option)."""

from __future__ import annotations

import pytest
from tests.apps.reconstruct.scene_helpers import make_scene, write_colmap

from mvsblocks.apps.reconstruct import ReconstructConfig, detect_input, reconstruct
from mvsblocks.io import DataFormatError

CONFIG = ReconstructConfig(num_views=2, max_size=64, device="cpu")


@pytest.fixture(scope="module")
def scene():
    return make_scene(2)


def test_detection(tmp_path, scene):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        detect_input(tmp_path / "nothing")
    with pytest.raises(ValueError, match="not a reconstruction input"):
        detect_input(tmp_path)
    (tmp_path / "pair.txt").write_text("0\n")
    with pytest.raises(FileNotFoundError, match="cams"):
        detect_input(tmp_path)
    workspace = write_colmap(scene, tmp_path / "ws", binary=False)
    found = detect_input(workspace)
    assert found.path == workspace / "sparse" and found.images == workspace / "images"


def test_bad_colmap_models(tmp_path, scene):
    workspace = write_colmap(scene, tmp_path / "ws", binary=False)
    sparse = workspace / "sparse"
    points = (sparse / "points3D.txt").read_text()
    (sparse / "points3D.txt").write_text("")
    images = (sparse / "images.txt").read_text()
    lines = images.splitlines()
    (sparse / "images.txt").write_text("".join(line + "\n\n" for line in lines[0::2]))  # keep poses, drop 2D points
    with pytest.raises(ValueError, match=r"points3D\.txt holds no 3D points"):
        reconstruct(workspace, tmp_path / "out", CONFIG)
    (sparse / "points3D.txt").write_text(points)
    (sparse / "images.txt").write_text(images)
    (workspace / "images" / "view1.png").unlink()
    with pytest.raises(FileNotFoundError, match="view1.png"):
        reconstruct(workspace, tmp_path / "out", CONFIG)
    (sparse / "cameras.txt").write_text("1 FISHEYE 96 64 1 2 3\n")
    with pytest.raises(DataFormatError, match=r"cameras\.txt: line 1: unsupported camera model"):
        reconstruct(workspace, tmp_path / "out", CONFIG)
    for name in ("images.txt", "cameras.txt", "points3D.txt"):
        (sparse / name).write_text("")
    with pytest.raises(ValueError, match=r"images\.txt lists no images"):
        reconstruct(workspace, tmp_path / "out", CONFIG)
    assert not (tmp_path / "out").exists()  # nothing written for a bad input


def test_missing_checkpoint(tmp_path, scene):
    workspace = write_colmap(scene, tmp_path / "ws", binary=True)
    config = ReconstructConfig(checkpoint=str(tmp_path / "none.ckpt"))
    with pytest.raises(FileNotFoundError, match="none.ckpt"):
        reconstruct(workspace, tmp_path / "out", config)
