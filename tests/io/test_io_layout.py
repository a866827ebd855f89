"""The evaluation-layout writer and the path conventions."""

import numpy as np
import pytest

from mvsblocks.io import (
    camera_angle_pairs,
    dtu_view_files,
    eval_view_files,
    read_cam,
    read_image,
    read_mask,
    read_pair,
    read_pfm,
    write_eval_layout,
)


def _scene(num_views=3, height=32, width=64):
    rng = np.random.default_rng(1)
    images = rng.integers(0, 256, size=(num_views, height, width, 3)).astype(np.float32) / 255
    K = np.array([[40.0, 0, (width - 1) / 2], [0, 40.0, (height - 1) / 2], [0, 0, 1]])
    E = np.stack([np.eye(4)] * num_views)
    E[:, 0, 3] = -np.array([0.0, 3.0, 1.0, 6.0][:num_views])  # camera centres at x = 0, 3, 1, 6
    depths = rng.uniform(5, 15, size=(num_views, height, width)).astype(np.float32)
    return images, np.stack([K] * num_views), E, depths


def test_writes_the_eval_layout(tmp_path):
    images, K, E, depths = _scene()
    masks = depths > 8
    scan_dir = write_eval_layout(tmp_path, "toy", images, K, E, 5.0, 0.1, 101, depths=depths, masks=masks)
    assert scan_dir == tmp_path / "toy"
    files = eval_view_files(tmp_path, "toy", 2)
    assert files.image.name == "00000002.png" and files.cam.name == "00000002_cam.txt"
    np.testing.assert_array_equal(read_image(files.image), images[2])
    cam = read_cam(files.cam)
    np.testing.assert_array_equal(cam.intrinsic, K[2])
    np.testing.assert_array_equal(cam.extrinsic, E[2])
    assert (cam.depth_min, cam.depth_interval, cam.depth_num, cam.depth_max) == (5.0, 0.1, 101, None)
    np.testing.assert_array_equal(read_pfm(files.depth), depths[2])
    np.testing.assert_array_equal(read_mask(files.mask), masks[2])
    # Default pairs: every other view, the nearest camera centre (smallest angle) first.
    assert [p.src_views for p in read_pair(scan_dir / "pair.txt")] == [[2, 1], [2, 0], [0, 1]]


def test_channels_first_torch_input_custom_pairs_and_depth_max(tmp_path):
    torch = pytest.importorskip("torch")
    images, K, E, _ = _scene(2)
    chw = torch.from_numpy(images).permute(0, 3, 1, 2)
    pairs = [(0, [(1, 0.5)]), (1, [(0, 0.5)])]
    write_eval_layout(tmp_path, "s", chw, K, E, [1.0, 2.0], 0.5, 8, pairs=pairs, depth_max=[4.5, 5.5], image_ext=".jpg")
    files = eval_view_files(tmp_path, "s", 1)
    assert files.image.suffix == ".jpg" and files.depth is None and files.mask is None
    assert read_cam(files.cam)[2:] == (2.0, 0.5, 8, 5.5)
    assert read_pair(tmp_path / "s" / "pair.txt") == pairs


def test_refuses_to_overwrite(tmp_path):
    images, K, E, _ = _scene(2)
    write_eval_layout(tmp_path, "s", images, K, E, 1.0, 0.5, 8)
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_eval_layout(tmp_path, "s", images, K, E, 1.0, 0.5, 8)
    write_eval_layout(tmp_path, "s", images[:1], K[:1], E[:1], 1.0, 0.5, 8, overwrite=True)
    assert sorted(p.name for p in (tmp_path / "s" / "cams").iterdir()) == ["00000000_cam.txt"]


def test_validates_shapes(tmp_path):
    images, K, E, depths = _scene(2)
    with pytest.raises(ValueError, match=r"`images` must have shape \(V, H, W, 3\) or \(V, 3, H, W\)"):
        write_eval_layout(tmp_path, "s", images[0], K, E, 1.0, 0.5, 8)
    with pytest.raises(ValueError, match=r"`intrinsics` must have shape \(V, 3, 3\)"):
        write_eval_layout(tmp_path, "s", images, K[:1], E, 1.0, 0.5, 8)
    with pytest.raises(ValueError, match=r"`depth_min` must have shape \(V,\)"):
        write_eval_layout(tmp_path, "s", images, K, E, [1.0, 2.0, 3.0], 0.5, 8)
    with pytest.raises(ValueError, match=r"`depths` must have shape \(V, H, W\)"):
        write_eval_layout(tmp_path, "s", images, K, E, 1.0, 0.5, 8, depths=depths[:, :-1])
    with pytest.raises(ValueError, match="`depth_num` must be a positive integer"):
        write_eval_layout(tmp_path, "s", images, K, E, 1.0, 0.5, 0)
    assert not (tmp_path / "s").exists()


def test_camera_angle_pairs_scores_are_cosines():
    E = np.stack([np.eye(4)] * 2)
    E[1, 0, 3] = -10.0  # centre at x = 10, the scene point at z = 10: 45 degrees
    pairs = camera_angle_pairs(E, 10.0)
    assert pairs[0].src_views == [1] and pairs[0].sources[0][1] == pytest.approx(np.sqrt(0.5))


def test_missing_image_names_both_candidates(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"00000004\.jpg, .*00000004\.png"):
        eval_view_files(tmp_path, "scan9", 4)


def test_dtu_paths(tmp_path):
    files = dtu_view_files(tmp_path, "scan3", 0, 5)
    assert files.image == tmp_path / "Rectified" / "scan3_train" / "rect_001_5_r5000.png"
    assert files.cam == tmp_path / "Cameras" / "train" / "00000000_cam.txt"
    (tmp_path / "Cameras").mkdir()
    (tmp_path / "Cameras" / "00000000_cam.txt").write_text("")
    assert dtu_view_files(tmp_path, "scan3", 0, 5).cam == tmp_path / "Cameras" / "00000000_cam.txt"
