"""MVSDataset on tiny fake folders in both layouts."""

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from mvsblocks.data.image_fit import stride_sample
from mvsblocks.data.mvs_dataset import MVSDataset, make_depth_values
from mvsblocks.io import (
    CamFile,
    write_cam,
    write_eval_layout,
    write_image,
    write_mask,
    write_pair,
    write_pfm,
)

STAGES = ("stage1", "stage2", "stage3")


def _intrinsics(height, width, focal=60.0):
    return np.array([[focal, 0, (width - 1) / 2], [0, focal, (height - 1) / 2], [0, 0, 1]])


def _eval_scene(root, scan="scan1", num_views=4, height=64, width=96, with_gt=True):
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, size=(num_views, height, width, 3)).astype(np.float32) / 255
    K = np.stack([_intrinsics(height, width)] * num_views)
    E = np.stack([np.eye(4)] * num_views)
    E[:, 0, 3] = -np.arange(num_views, dtype=float)  # centres at x = 0, 1, 2, ...
    depths = rng.uniform(400, 900, size=(num_views, height, width)).astype(np.float32)
    depths[:, :5] = 0.0
    masks = depths > 500
    gt = {"depths": depths, "masks": masks} if with_gt else {}
    write_eval_layout(root, scan, images, K, E, 425.0, 2.5, 192, **gt)
    return images, K, E, depths, masks


def _unproject(K, E, u, v, z):
    cam = np.linalg.inv(K) @ np.array([u, v, 1.0]) * z
    return (np.linalg.inv(E) @ np.append(cam, 1.0))[:3]


def test_eval_layout_batch(tmp_path):
    images, K, E, depths, masks = _eval_scene(tmp_path)
    ds = MVSDataset(tmp_path, "eval", ["scan1"], num_views=3, num_depth=48, interval_scale=1.06)
    assert len(ds) == 4
    item = ds[1]
    view_ids = item["view_ids"].tolist()
    assert view_ids == [1, 0, 2] and item["ref_view"] == 1 and item["scan"] == "scan1"
    assert item["imgs"].shape == (3, 3, 64, 96) and item["imgs"].dtype == torch.float32
    assert torch.allclose(item["imgs"], torch.from_numpy(images[view_ids]).permute(0, 3, 1, 2))
    for key, scale, hw in zip(STAGES, (0.25, 0.5, 1.0), ((16, 24), (32, 48), (64, 96))):
        proj = item["proj_matrices"][key]
        assert proj.shape == (3, 2, 4, 4) and proj.dtype == torch.float32
        torch.testing.assert_close(proj[:, 0], torch.from_numpy(E[view_ids]).float())
        expected_K = K[view_ids].copy()
        expected_K[:, :2] *= scale
        torch.testing.assert_close(proj[:, 1, :3, :3], torch.from_numpy(expected_K).float())
        assert torch.all(proj[:, 1, 3, 3] == 1)
        step = round(1 / scale)
        assert item["depth"][key].shape == hw and item["depth"][key].dtype == torch.float32
        np.testing.assert_array_equal(item["depth"][key].numpy(), depths[1, ::step, ::step])
        np.testing.assert_array_equal(item["mask"][key].numpy(), masks[1, ::step, ::step].astype(np.float32))
    torch.testing.assert_close(item["depth_values"], make_depth_values(425.0, 2.5, 48, 1.06))
    assert item["depth_values"].shape == (48,) and item["depth_values"][1].item() == pytest.approx(425 + 2.65)


def test_eval_layout_collates_and_reads_depth_num(tmp_path):
    _eval_scene(tmp_path, "a")
    _eval_scene(tmp_path, "b", with_gt=False)
    ds = MVSDataset(tmp_path, num_views=2, num_depth=None, interval_scale=1.0)
    assert ds.scans == ["a", "b"] and len(ds) == 8
    batch = next(iter(DataLoader(ds, batch_size=2)))
    assert batch["imgs"].shape == (2, 2, 3, 64, 96)
    assert batch["proj_matrices"]["stage1"].shape == (2, 2, 2, 4, 4)
    assert batch["depth_values"].shape == (2, 192) and batch["depth"]["stage1"].shape == (2, 16, 24)
    assert "depth" not in ds[4] and "mask" not in ds[4]


def _dtu_scene(root, scan="scan1", num_views=3, cam_dir="Cameras/train", light=3):
    """DTU training layout: 128x160 images, cams and GT at 1/4 (32x40), like the real 640x512 / 160x128."""
    rng = np.random.default_rng(1)
    pairs = [(v, [(s, 1.0) for s in range(num_views) if s != v]) for v in range(num_views)]
    write_pair(root / "Cameras" / "pair.txt", pairs)
    K_quarter = _intrinsics(32, 40, focal=90.0)
    depths = []
    for vid in range(num_views):
        E = np.eye(4)
        E[0, 3] = -5.0 * vid
        write_cam(root / cam_dir / f"{vid:08d}_cam.txt", CamFile(E, K_quarter, 425.0, 2.5))
        write_image(
            root / "Rectified" / f"{scan}_train" / f"rect_{vid + 1:03d}_{light}_r5000.png",
            rng.uniform(size=(128, 160, 3)),
        )
        depth = rng.uniform(500, 800, size=(32, 40)).astype(np.float32)
        depths.append(depth)
        write_pfm(root / "Depths" / f"{scan}_train" / f"depth_map_{vid:04d}.pfm", depth)
        write_mask(root / "Depths" / f"{scan}_train" / f"depth_visual_{vid:04d}.png", depth > 650)
    return K_quarter, depths


@pytest.mark.parametrize("cam_dir", ["Cameras/train", "Cameras"])
def test_dtu_layout_batch(tmp_path, cam_dir):
    K_quarter, depths = _dtu_scene(tmp_path, cam_dir=cam_dir)
    (tmp_path / "train.txt").write_text("# DTU training scans\nscan1\n\n")
    ds = MVSDataset(tmp_path, "dtu_train", tmp_path / "train.txt", num_views=3, lights=(3,))
    assert len(ds) == 3
    item = ds[2]
    assert item["view_ids"].tolist() == [2, 0, 1]
    assert item["imgs"].shape == (3, 3, 128, 160)
    # The cams describe 1/4 resolution: stage1 K is the file's K, stage3 K is 4x.
    torch.testing.assert_close(item["proj_matrices"]["stage1"][0, 1, :3, :3], torch.from_numpy(K_quarter).float())
    K_full = torch.from_numpy(K_quarter).float().clone()
    K_full[:2] *= 4
    torch.testing.assert_close(item["proj_matrices"]["stage3"][0, 1, :3, :3], K_full)
    # The stored 1/4-resolution GT comes back exactly at stage1 and is nearest-upsampled above it.
    np.testing.assert_array_equal(item["depth"]["stage1"].numpy(), depths[2])
    assert item["depth"]["stage2"].shape == (64, 80) and item["depth"]["stage3"].shape == (128, 160)
    np.testing.assert_array_equal(item["depth"]["stage3"].numpy()[::4, ::4], depths[2])
    np.testing.assert_array_equal(item["mask"]["stage1"].numpy(), (depths[2] > 650).astype(np.float32))
    assert item["depth_values"].shape == (192,) and item["depth_values"][0] == 425.0
    assert item["depth_values"][-1].item() == pytest.approx(425 + 191 * 2.5 * 1.06, rel=1e-6)


def test_dtu_lights_multiply_samples_and_missing_image_names_the_path(tmp_path):
    _dtu_scene(tmp_path)
    ds = MVSDataset(tmp_path, "dtu_train", ["scan1"], num_views=2, lights=(3,))
    assert len(ds) == 3 and MVSDataset(tmp_path, "dtu_train", num_views=2, lights=(3,)).scans == ["scan1"]
    for name in ("rect_001_0_r5000.png", "rect_002_0_r5000.png", "rect_003_0_r5000.png"):
        (tmp_path / "Rectified" / "scan1_train" / name).write_bytes(
            (tmp_path / "Rectified" / "scan1_train" / name.replace("_0_", "_3_")).read_bytes()
        )
    assert len(MVSDataset(tmp_path, "dtu_train", ["scan1"], num_views=2, lights=(3, 0))) == 6
    (tmp_path / "Rectified" / "scan1_train" / "rect_002_0_r5000.png").unlink()
    # the missing image of light 0 is found when the dataset is built, not when an item is read
    with pytest.raises(FileNotFoundError, match=r"scan 'scan1': view 1 .*rect_002_0_r5000\.png"):
        MVSDataset(tmp_path, "dtu_train", ["scan1"], num_views=2, lights=(3, 0))
    with pytest.raises(ValueError, match=r"light index 7 is out of range \[0, 7\)"):
        MVSDataset(tmp_path, "dtu_train", ["scan1"], lights=(7,))


def test_not_a_multiple_of_32_is_a_clear_error_and_crop_fixes_it(tmp_path):
    images, K, E, depths, _ = _eval_scene(tmp_path, height=64, width=80)
    ds = MVSDataset(tmp_path, num_views=2)
    with pytest.raises(ValueError, match=r"image size 64x80 \(H x W\) is not a multiple of 32.*crop_to_multiple=True"):
        ds[0]
    item = MVSDataset(tmp_path, num_views=2, crop_to_multiple=True)[0]
    assert item["imgs"].shape == (2, 3, 64, 64) and item["depth"]["stage3"].shape == (64, 64)
    torch.testing.assert_close(item["imgs"][0], torch.from_numpy(images[0, :, 8:72]).permute(2, 0, 1))
    K_crop = item["proj_matrices"]["stage3"][0, 1, :3, :3].double().numpy()
    assert K_crop[0, 2] == pytest.approx(K[0, 0, 2] - 8)
    # The cropped pixel (u, v) and the original pixel (u + 8, v) back-project to the same world point.
    u, v = 20, 40
    z = item["depth"]["stage3"][v, u].item()
    np.testing.assert_allclose(
        _unproject(K_crop, E[0], u, v, z), _unproject(K[0], E[0], u + 8, v, depths[0, v, u + 8]), rtol=1e-5
    )


def test_max_hw_resizes_images_intrinsics_and_gt(tmp_path):
    _, K, _, _, _ = _eval_scene(tmp_path, height=128, width=192)
    item = MVSDataset(tmp_path, num_views=2, max_hw=(64, 100))[0]
    assert item["imgs"].shape == (2, 3, 64, 96)
    K_new = item["proj_matrices"]["stage3"][0, 1, :3, :3].double().numpy()
    np.testing.assert_allclose(K_new[0], [K[0, 0, 0] / 2, 0, (K[0, 0, 2] + 0.5) / 2 - 0.5], rtol=1e-6)
    assert item["depth"]["stage1"].shape == (16, 24) and item["mask"]["stage3"].shape == (64, 96)


def test_errors(tmp_path):
    _eval_scene(tmp_path)
    ds = MVSDataset(tmp_path, num_views=4)
    with pytest.raises(IndexError, match=r"sample index 4 is out of range \[0, 4\)"):
        ds[4]
    with pytest.raises(ValueError, match="reference view 0 of scan 'scan1' has 3 source views but num_views=5"):
        MVSDataset(tmp_path, num_views=5)
    with pytest.raises(ValueError, match="`layout` must be one of"):
        MVSDataset(tmp_path, "dtu")
    with pytest.raises(FileNotFoundError, match=r"nolist\.txt"):
        MVSDataset(tmp_path, scans=tmp_path / "nolist.txt")
    with pytest.raises(FileNotFoundError, match=r"scan7[/\\]pair\.txt"):
        MVSDataset(tmp_path, scans=["scan7"])
    cam = tmp_path / "scan1" / "cams" / "00000002_cam.txt"
    cam.write_text(cam.read_text().replace("intrinsic", "intrinsics"))
    with pytest.raises(ValueError, match=r"00000002_cam\.txt: line 7: expected the 'intrinsic' header"):
        ds[0]
    cam.unlink()
    with pytest.raises(FileNotFoundError, match=r"00000002_cam\.txt"):
        ds[0]


def test_stride_sample():
    a = np.arange(32).reshape(4, 8)
    np.testing.assert_array_equal(stride_sample(a, (2, 4)), a[::2, ::2])
    up = stride_sample(a, (8, 16))
    np.testing.assert_array_equal(up[::2, ::2], a)


def test_resize_hw_scales_x_and_y_separately(tmp_path):
    _, K, _, _, _ = _eval_scene(tmp_path, height=64, width=80)
    item = MVSDataset(tmp_path, num_views=2, resize_hw=(32, 64))[0]
    assert item["imgs"].shape == (2, 3, 32, 64) and item["depth"]["stage3"].shape == (32, 64)
    K_new = item["proj_matrices"]["stage3"][0, 1, :3, :3].double().numpy()
    np.testing.assert_allclose(np.diag(K_new)[:2], [K[0, 0, 0] * 0.8, K[0, 1, 1] * 0.5], rtol=1e-6)
    with pytest.raises(ValueError, match="either `max_hw` or `resize_hw`"):
        MVSDataset(tmp_path, max_hw=(32, 32), resize_hw=(32, 32))
