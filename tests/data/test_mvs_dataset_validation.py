"""MVSDataset validates a scene's files when it is built, and takes depth_num / interval_scale from the cams."""

import numpy as np
import pytest
import torch

from mvsblocks.data import MVSDataset, make_depth_values
from mvsblocks.io import CamFile, DataFormatError, write_cam, write_eval_layout, write_image, write_pair


def _scene(root, scan="scan1", num_views=3, depth_num=64, with_gt=True, image_ext=".png"):
    images = np.random.default_rng(0).uniform(size=(num_views, 32, 64, 3))
    K = np.stack([np.array([[40.0, 0, 31.5], [0, 40, 15.5], [0, 0, 1]])] * num_views)
    E = np.stack([np.eye(4)] * num_views)
    E[:, 0, 3] = -np.arange(num_views)
    depths = np.full((num_views, 32, 64), 7.0, np.float32) if with_gt else None
    write_eval_layout(root, scan, images, K, E, 5.0, 0.1, depth_num, depths=depths, image_ext=image_ext)
    return root / scan


@pytest.mark.parametrize(
    ("remove", "match"),
    [
        ("images/00000002.png", r"no image for view 2 of scan 'scan1'.*00000002\.png"),
        ("cams/00000001_cam.txt", r"scan 'scan1': view 1 \(a source view of reference view 0.*00000001_cam\.txt"),
        ("depths/00000002.pfm", r"scan 'scan1': view 2 \(reference view.*no ground-truth depth in .*depths"),
    ],
)
def test_missing_files_are_found_at_construction(tmp_path, remove, match):
    scan = _scene(tmp_path)
    (scan / remove).unlink()
    with pytest.raises(FileNotFoundError, match=match):
        MVSDataset(tmp_path, "eval", ["scan1"], num_views=2)


def test_malformed_cam_and_pair_are_found_at_construction(tmp_path):
    scan = _scene(tmp_path)
    cam = scan / "cams" / "00000001_cam.txt"
    cam.write_text(cam.read_text().replace("5.0 0.1", "5.0 -0.1"))
    with pytest.raises(DataFormatError, match=r"00000001_cam\.txt: line 12: depth_min and depth_interval must be > 0"):
        MVSDataset(tmp_path, "eval", ["scan1"], num_views=2)
    (scan / "pair.txt").write_text("2\n0\n1 0 1.0\n1\n1 0 1.0\n")
    with pytest.raises(DataFormatError, match=r"pair\.txt: line 3: source view 0 of reference 0 is paired with itself"):
        MVSDataset(tmp_path, "eval", ["scan1"], num_views=2)


def test_a_view_in_pair_txt_without_files_is_found_at_construction(tmp_path):
    scan = _scene(tmp_path, num_views=3)
    write_pair(scan / "pair.txt", [(v, [((v + 1) % 4, 1.0)]) for v in range(4)], overwrite=True)  # view 3 has no files
    with pytest.raises(FileNotFoundError, match=r"no image for view 3 of scan 'scan1'"):
        MVSDataset(tmp_path, "eval", ["scan1"], num_views=2)


def test_dtu_reference_views_need_their_depth(tmp_path):
    write_pair(tmp_path / "Cameras" / "pair.txt", [(0, [(1, 1.0)]), (1, [(0, 1.0)])])
    for view in range(2):
        write_cam(tmp_path / "Cameras" / f"{view:08d}_cam.txt", CamFile(np.eye(4), np.eye(3), 425.0, 2.5))
        write_image(tmp_path / "Rectified" / "scan1_train" / f"rect_{view + 1:03d}_3_r5000.png", np.zeros((32, 32, 3)))
    with pytest.raises(FileNotFoundError, match=r"scan 'scan1': view 0 \(reference view.*no ground-truth depth map"):
        MVSDataset(tmp_path, "dtu_train", ["scan1"], num_views=2, lights=(3,))


def test_depth_num_and_interval_come_from_the_cams_unless_forced(tmp_path):
    _scene(tmp_path, depth_num=64)
    item = MVSDataset(tmp_path, "eval", ["scan1"], num_views=2)[0]
    # the cam's depth_num (64) and its exact interval (interval_scale 1.0), as general_eval.py reads them
    torch.testing.assert_close(item["depth_values"], make_depth_values(5.0, 0.1, 64, 1.0))
    forced = MVSDataset(tmp_path, "eval", ["scan1"], num_views=2, num_depth=16, interval_scale=1.06)[0]
    torch.testing.assert_close(forced["depth_values"], make_depth_values(5.0, 0.1, 16, 1.06))


def test_two_value_dtu_cams_default_to_192_planes_and_1_06(tmp_path):
    scan = _scene(tmp_path, num_views=2)
    for view in range(2):
        path = scan / "cams" / f"{view:08d}_cam.txt"
        path.write_text(path.read_text().replace("5.0 0.1 64", "5.0 0.1"))
    item = MVSDataset(tmp_path, "eval", ["scan1"], num_views=2)[0]
    torch.testing.assert_close(item["depth_values"], make_depth_values(5.0, 0.1, 192, 1.06))


def test_interval_scale_is_validated(tmp_path):
    _scene(tmp_path)
    with pytest.raises(ValueError, match="`interval_scale` must be > 0"):
        MVSDataset(tmp_path, "eval", ["scan1"], num_views=2, interval_scale=0.0)
    with pytest.raises(ValueError, match="lists a scan twice"):
        MVSDataset(tmp_path, "eval", ["scan1", "scan1"], num_views=2)
