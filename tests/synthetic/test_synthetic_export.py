"""write_synthetic_scenes (mvsblocks.synthetic.export): the scenes read back through MVSDataset."""

import numpy as np
import pytest
import torch

from mvsblocks.data import MVSDataset
from mvsblocks.synthetic import SyntheticMVSDataset, write_synthetic_scenes


def test_written_scene_reads_back_as_the_dataset_item(tmp_path):
    kwargs = dict(num_views=2, height=32, width=64, num_depth=8)
    (scan,) = write_synthetic_scenes(tmp_path, 1, seed=3, **kwargs)
    assert scan == tmp_path / "scan1"
    assert sorted(p.name for p in scan.iterdir()) == ["cams", "depths", "images", "masks", "pair.txt"]
    item = MVSDataset(tmp_path, "eval", None, num_views=2, num_depth=8, interval_scale=1.0)[0]
    expected = SyntheticMVSDataset(1, seed=3, num_views=2, height=32, width=64, num_depth=8)[0]
    torch.testing.assert_close(item["depth_values"], expected["depth_values"], rtol=1e-6, atol=1e-4)
    torch.testing.assert_close(item["depth"]["stage3"], expected["depth"]["stage3"], rtol=1e-6, atol=1e-4)
    with pytest.raises(FileExistsError):
        write_synthetic_scenes(tmp_path, 1, seed=3, **kwargs)
    write_synthetic_scenes(tmp_path, 1, seed=3, overwrite=True, **kwargs)


# ------------------------------------------------------------------ the official loader's view of the output


def _official_pairs(scan):
    """pair.txt the way CasMVSNet/DDR-Net general_eval.py reads it: N, then (ref, 'n id score ...') lines."""
    with open(scan / "pair.txt") as handle:
        count = int(handle.readline())
        metas = []
        for _ in range(count):
            ref = int(handle.readline().rstrip())
            metas.append((ref, [int(x) for x in handle.readline().rstrip().split()[1::2]]))
    return metas


def _official_cam(path, ndepths):
    """A cam file by fixed line numbers (extrinsic lines 1-4, intrinsic 7-9, depth line 11), as general_eval.py."""
    with open(path) as handle:
        lines = [line.rstrip() for line in handle.readlines()]
    extrinsic = np.array(" ".join(lines[1:5]).split(), dtype=np.float32).reshape(4, 4)
    intrinsic = np.array(" ".join(lines[7:10]).split(), dtype=np.float32).reshape(3, 3)
    fields = lines[11].split()
    depth_min, depth_interval = float(fields[0]), float(fields[1])
    if len(fields) >= 3:
        depth_max = depth_min + int(float(fields[2])) * depth_interval
        depth_interval = (depth_max - depth_min) / ndepths
    values = np.arange(depth_min, depth_interval * (ndepths - 0.5) + depth_min, depth_interval, dtype=np.float32)
    return extrinsic, intrinsic, values


def test_jpg_output_reads_unchanged_through_the_official_loader_conventions(tmp_path):
    from PIL import Image

    from mvsblocks.synthetic import item_seed, make_sample

    views, height, width, planes = 3, 64, 96, 16
    (scan,) = write_synthetic_scenes(
        tmp_path, 1, seed=5, num_views=views, height=height, width=width, num_depth=planes, image_format="jpg"
    )
    expected = make_sample(
        item_seed(5, 0), num_views=views, height=height, width=width, num_depth=planes, with_points=False
    )
    metas = _official_pairs(scan)
    assert [ref for ref, _ in metas] == list(range(views))
    assert all(sorted(src) == [v for v in range(views) if v != ref] for ref, src in metas)
    for view in range(views):
        image = np.array(Image.open(scan / "images" / f"{view:08d}.jpg"), dtype=np.float32) / 255.0
        assert image.shape == (height, width, 3)
        assert np.abs(image - expected.images[view].permute(1, 2, 0).numpy()).mean() < 0.03  # JPEG, quality 95
        extrinsic, intrinsic, values = _official_cam(scan / "cams" / f"{view:08d}_cam.txt", planes)
        np.testing.assert_array_equal(extrinsic, expected.extrinsics[view].numpy())
        np.testing.assert_array_equal(intrinsic, expected.intrinsics[view].numpy())
        np.testing.assert_allclose(values, expected.depth_values.numpy(), rtol=1e-6)
    # the library reads the same folder with its defaults (depth_num and interval_scale=1.0 from the cams)
    item = MVSDataset(tmp_path, "eval", None, num_views=views)[0]
    torch.testing.assert_close(item["depth_values"], expected.depth_values, rtol=1e-6, atol=1e-4)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"height": 33}, r"`height` must be a multiple of 32 .*got 33; use 32 or 64"),
        ({"width": 100}, r"`width` must be a multiple of 32 .*use 96 or 128"),
        ({"height": 0}, r"`height` must be an integer >= 32"),
        ({"num_views": 1}, r"`num_views` must be an integer >= 2 \(a reference and at least one source view\)"),
        ({"num_depth": 1}, r"`num_depth` must be an integer >= 2"),
        ({"num_scenes": 0}, r"`num_scenes` must be an integer >= 1"),
        ({"image_format": "tiff"}, r"`image_format` must be one of \['jpg', 'png'\]"),
        ({"num_views": 2.5}, r"`num_views` must be an integer"),
    ],
)
def test_refuses_sizes_the_network_cannot_take_before_writing(tmp_path, kwargs, match):
    arguments = {"num_scenes": 1, "num_views": 2, "height": 32, "width": 32, "num_depth": 8, **kwargs}
    num_scenes = arguments.pop("num_scenes")
    with pytest.raises(ValueError, match=match):
        write_synthetic_scenes(tmp_path / "out", num_scenes, **arguments)
    assert not (tmp_path / "out").exists()


def test_existing_scene_refused_before_any_scene_is_written_and_no_litter(tmp_path):
    kwargs = dict(num_views=2, height=32, width=32, num_depth=8)
    write_synthetic_scenes(tmp_path, 1, seed=1, **kwargs)
    (tmp_path / "scan1").rename(tmp_path / "scan2")
    with pytest.raises(FileExistsError, match=r"scan2.*overwrite=True"):
        write_synthetic_scenes(tmp_path, 2, seed=1, **kwargs)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scan2"]  # scan1 was not written first


def test_overwrite_failure_keeps_the_old_scenes(tmp_path, monkeypatch):
    import mvsblocks.io.layout as layout_module

    kwargs = dict(num_views=2, height=32, width=32, num_depth=8)
    write_synthetic_scenes(tmp_path, 1, seed=1, **kwargs)
    before = {p.relative_to(tmp_path): p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device (injected)")

    monkeypatch.setattr(layout_module, "write_mask", full_disk)
    with pytest.raises(OSError, match="injected"):
        write_synthetic_scenes(tmp_path, 1, seed=2, overwrite=True, **kwargs)
    after = {p.relative_to(tmp_path): p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    assert after == before and sorted(p.name for p in tmp_path.iterdir()) == ["scan1"]
