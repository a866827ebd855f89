"""COLMAP inputs as users have them on disk: the mapper's numbered models, photo folders, distorted images."""

from __future__ import annotations

import logging
import shutil

import numpy as np
import pytest
from tests.apps.reconstruct.scene_helpers import make_scene, write_colmap

from mvsblocks.apps.reconstruct import ReconstructConfig, detect_input, reconstruct
from mvsblocks.apps.reconstruct.sources import PHOTOS, registered_images
from mvsblocks.io import read_image
from mvsblocks.io.colmap_model import ColmapCamera
from mvsblocks.io.undistort import crop_camera, undistort_colmap_image, valid_crop


@pytest.fixture(scope="module")
def scene():
    return make_scene(0)


def _mapper_layout(scene, root, keep):
    """A workspace ``root`` whose ``sparse/`` holds ``0/`` (two images) and ``1/`` (all of them), binary."""
    full = write_colmap(scene, root / "full", binary=True)
    (root / "ws" / "sparse").mkdir(parents=True)
    shutil.copytree(full / "images", root / "ws" / "images")
    shutil.copytree(full / "sparse", root / "ws" / "sparse" / "1")
    small = write_colmap(scene._replace(visibility=scene.visibility & keep[:, None]), root / "small", binary=True)
    shutil.copytree(small / "sparse", root / "ws" / "sparse" / "0")
    return root / "ws"


def test_numbered_models_take_the_largest_and_say_so(scene, tmp_path, caplog):
    ws = write_colmap(scene, tmp_path / "plain", binary=True)
    (ws / "sparse").rename(tmp_path / "model")
    (ws / "sparse").mkdir()
    (tmp_path / "model").rename(ws / "sparse" / "0")
    assert detect_input(ws).path == ws / "sparse" / "0"  # the mapper's single model sparse/0
    ws2 = write_colmap(scene, tmp_path / "second", binary=False)
    shutil.copytree(ws2 / "sparse", ws / "sparse" / "1")
    (ws / "sparse" / "1" / "images.txt").write_text(
        "\n".join((ws / "sparse" / "1" / "images.txt").read_text().splitlines()[:2]) + "\n"
    )  # model 1 registers one image only
    assert registered_images(ws / "sparse" / "0") == 4 and registered_images(ws / "sparse" / "1") == 1
    with caplog.at_level(logging.WARNING):
        assert detect_input(ws).path == ws / "sparse" / "0"
    assert "--model" in caplog.text and "0: 4, 1: 1" in caplog.text
    assert detect_input(ws, model=1).path == ws / "sparse" / "1"
    with pytest.raises(FileNotFoundError, match="model. 5"):
        detect_input(ws, model=5)


def test_model_needs_a_workspace(scene, tmp_path):
    ws = write_colmap(scene, tmp_path / "ws", binary=True)
    with pytest.raises(ValueError, match="`model`"):
        detect_input(ws / "sparse", images=ws / "images", model=0)
    with pytest.raises(ValueError, match="`model` must be an integer"):
        ReconstructConfig(model=-1)


def test_photo_folder_is_recognised(scene, tmp_path):
    ws = write_colmap(scene, tmp_path / "ws", binary=True)
    assert detect_input(ws / "images").kind == PHOTOS
    (tmp_path / "one").mkdir()
    shutil.copy(next((ws / "images").iterdir()), tmp_path / "one")
    with pytest.raises(ValueError, match="at least two photos"):
        detect_input(tmp_path / "one")


def test_undistorted_images_have_no_black_border(scene, tmp_path):
    camera = ColmapCamera(1, "OPENCV", 96, 64, np.array([70.0, 70.0, 48.0, 32.0, 0.25, 0.05, 0.0, 0.0]))
    crop = valid_crop(camera)
    white = undistort_colmap_image(np.ones((64, 96, 3)), camera)
    inside = white[crop.y0 : crop.y1, crop.x0 : crop.x1]
    assert inside.min() > 0.99 and white.min() < 0.5  # the full image has black corners, the crop none
    for side in (crop.x0 - 1, crop.x1):  # the crop is maximal on the long sides: one more column is black
        assert white[crop.y0 : crop.y1, side].min() < 0.99 if 0 <= side < 96 else True
    moved = crop_camera(camera, crop)
    assert (moved.width, moved.height) == (crop.x1 - crop.x0, crop.y1 - crop.y0)
    assert moved.params[2] == pytest.approx(48.0 - crop.x0) and moved.params[3] == pytest.approx(32.0 - crop.y0)


def test_distorted_workspace_feeds_no_black_pixels(scene, tmp_path):
    dist = np.array([0.2, 0.05, 0.0, 0.0])
    white = scene._replace(images=np.ones_like(scene.images))  # any black pixel fed comes from undistortion
    ws = write_colmap(white, tmp_path / "ws", binary=True, model="OPENCV", dist=dist)
    config = ReconstructConfig(method="plane-sweep", num_views=3, max_size=96, device="cpu")
    result = reconstruct(ws, tmp_path / "out", config)
    image = read_image(result.out_dir / "images" / "00000000.png")
    assert image.shape[0] < 64 or image.shape[1] < 96  # cropped, then fitted to multiples of 32
    assert image.min() > 0.95
