"""make_sample and SyntheticMVSDataset of mvsblocks.synthetic: layout, stride convention, determinism."""

from __future__ import annotations

import pytest
import torch
from torch.utils.data import DataLoader

from mvsblocks.geometry import Cameras, cameras_to_casmvsnet, project_points
from mvsblocks.synthetic import (
    STAGE_SCALES,
    Difficulty,
    SyntheticMVSDataset,
    covering_depth_values,
    make_sample,
    render_depth,
)

H, W, V, D = 64, 96, 3, 48


@pytest.fixture(scope="module")
def sample():
    return make_sample(7, num_views=V, height=H, width=W, num_depth=D)


def test_sample_shapes_and_dtypes(sample):
    assert sample.images.shape == (V, 3, H, W) and sample.images.dtype == torch.float32
    assert sample.intrinsics.shape == (V, 3, 3) and sample.intrinsics.dtype == torch.float32
    assert sample.extrinsics.shape == (V, 4, 4) and sample.extrinsics.dtype == torch.float32
    for stage, scale in STAGE_SCALES.items():
        size = (int(H * scale), int(W * scale))
        assert sample.depth_ms[stage].shape == size and sample.depth_ms[stage].dtype == torch.float32
        assert sample.mask_ms[stage].shape == size and sample.mask_ms[stage].dtype == torch.bool
    assert sample.depth_values.shape == (D,) and sample.depth_values.dtype == torch.float32
    assert sample.points.ndim == 2 and sample.points.shape[1] == 3


def test_stage_depth_follows_the_stride_convention(sample):
    # stage pixel i is full-resolution pixel i / s: stage1 (4i, 4j), stage2 (2i, 2j)
    full, full_mask = sample.depth_ms["stage3"], sample.mask_ms["stage3"]
    torch.testing.assert_close(sample.depth_ms["stage1"], full[::4, ::4], rtol=1e-6, atol=0)
    torch.testing.assert_close(sample.depth_ms["stage2"], full[::2, ::2], rtol=1e-6, atol=0)
    assert torch.equal(sample.mask_ms["stage1"], full_mask[::4, ::4])
    assert torch.equal(sample.mask_ms["stage2"], full_mask[::2, ::2])
    # and the full-resolution reference depth is the exact render of the scene
    depth, _ = render_depth(sample.scene, sample.intrinsics[:1], sample.extrinsics[:1], H, W)
    torch.testing.assert_close(depth[0], full, rtol=1e-6, atol=0)


def test_depth_values_cover_the_reference_depth(sample):
    depth = sample.depth_ms["stage3"][sample.mask_ms["stage3"]]
    values = sample.depth_values
    assert float(values[0]) < float(depth.min()) and float(values[-1]) > float(depth.max())
    steps = values.diff()
    torch.testing.assert_close(steps, steps[:1].expand_as(steps), rtol=1e-4, atol=1e-4)
    fixed = covering_depth_values(torch.tensor([[600.0, 700.0]]), torch.ones(1, 2, dtype=torch.bool), 192, 2.65, 0.0)
    torch.testing.assert_close(fixed, 600.0 + torch.arange(192) * 2.65)
    dtu = covering_depth_values(
        torch.tensor([[600.0, 700.0]]), torch.ones(1, 2, dtype=torch.bool), 192, 2.65, 0.0, 425.0
    )
    torch.testing.assert_close(dtu, 425.0 + torch.arange(192) * 2.5 * 1.06)


def test_points_are_the_back_projected_depth_of_all_views(sample):
    assert sample.points.shape[0] == int(sum(int(m.sum()) for m in _all_view_masks(sample)))
    # the reference's points come first; projected into the reference they land on their pixels
    count = int(sample.mask_ms["stage3"].sum())
    uv, z = project_points(sample.points[None, :count], sample.intrinsics[:1], sample.extrinsics[:1])
    v, u = sample.mask_ms["stage3"].nonzero().unbind(-1)
    torch.testing.assert_close(uv[0], torch.stack([u, v], dim=-1).float(), atol=2e-3, rtol=0)
    torch.testing.assert_close(z[0], sample.depth_ms["stage3"][v, u], rtol=1e-5, atol=0)
    fewer = make_sample(7, num_views=V, height=H, width=W, num_depth=D, max_points=1000)
    assert fewer.points.shape == (1000, 3)


def _all_view_masks(sample):
    return render_depth(sample.scene, sample.intrinsics, sample.extrinsics, H, W)[1]


def test_sample_determinism():
    kwargs = {"num_views": 2, "height": 32, "width": 64, "num_depth": 16, "with_points": False}
    first, again, other = make_sample(3, **kwargs), make_sample(3, **kwargs), make_sample(4, **kwargs)
    assert torch.equal(first.images, again.images) and torch.equal(first.extrinsics, again.extrinsics)
    assert torch.equal(first.depth_values, again.depth_values)
    assert not torch.equal(first.images, other.images)
    assert not torch.equal(first.depth_ms["stage3"], other.depth_ms["stage3"])


def test_dataset_item_layout():
    ds = SyntheticMVSDataset(4, seed=1, num_views=V, height=H, width=W, num_depth=D)
    assert len(ds) == 4
    item = ds[2]
    assert set(item) == {"imgs", "proj_matrices", "depth", "mask", "depth_values"}
    assert item["imgs"].shape == (V, 3, H, W) and item["imgs"].dtype == torch.float32
    assert item["depth_values"].shape == (D,) and item["depth_values"].dtype == torch.float32
    sample = ds.sample(2)
    for stage, scale in STAGE_SCALES.items():
        proj = item["proj_matrices"][stage]
        assert proj.shape == (V, 2, 4, 4) and proj.dtype == torch.float32
        assert torch.equal(proj[:, 0], sample.extrinsics)
        expected_K = sample.intrinsics.clone()
        expected_K[:, :2] *= scale
        assert torch.equal(proj[:, 1, :3, :3], expected_K)
        assert bool((proj[:, 1, 3, 3] == 1).all())
        size = (int(H * scale), int(W * scale))
        assert item["depth"][stage].shape == size and item["depth"][stage].dtype == torch.float32
        assert item["mask"][stage].shape == size and item["mask"][stage].dtype == torch.float32
        assert set(item["mask"][stage].unique().tolist()) <= {0.0, 1.0}
        assert torch.equal(item["depth"][stage], sample.depth_ms[stage])
    # the layout is the library's own CasMVSNet adapter applied to the full-resolution cameras
    cams = Cameras(sample.intrinsics[None], sample.extrinsics[None])
    for stage, proj in cameras_to_casmvsnet(cams).items():
        torch.testing.assert_close(item["proj_matrices"][stage], proj[0])


def test_dataset_determinism_and_collate():
    kwargs = {"num_views": 2, "height": 32, "width": 64, "num_depth": 16}
    ds, same, other_seed = (SyntheticMVSDataset(3, seed=s, **kwargs) for s in (5, 5, 6))
    assert torch.equal(ds[1]["imgs"], same[1]["imgs"])
    assert torch.equal(ds[-1]["imgs"], ds[2]["imgs"])
    assert not torch.equal(ds[0]["imgs"], ds[1]["imgs"])
    assert not torch.equal(ds[1]["imgs"], other_seed[1]["imgs"])
    batch = next(iter(DataLoader(ds, batch_size=2)))
    assert batch["imgs"].shape == (2, 2, 3, 32, 64)
    assert batch["proj_matrices"]["stage1"].shape == (2, 2, 2, 4, 4)
    assert batch["depth_values"].shape == (2, 16)


def test_dataset_with_difficulty_and_fixed_interval():
    ds = SyntheticMVSDataset(
        1,
        num_views=2,
        height=32,
        width=64,
        num_depth=192,
        depth_interval=2.65,
        depth_min=425.0,
        difficulty=Difficulty(textureless=0.5, thin_structures=2, depth_gap=100.0),
    )
    values = ds[0]["depth_values"]
    torch.testing.assert_close(values, 425.0 + torch.arange(192) * 2.65)


@pytest.mark.parametrize(("height", "width", "name"), [(60, 64, "height"), (64, 100, "width"), (0, 64, "height")])
def test_sizes_must_be_multiples_of_32(height, width, name):
    with pytest.raises(ValueError, match=name):
        SyntheticMVSDataset(1, height=height, width=width)
    with pytest.raises(ValueError, match=name):
        make_sample(0, height=height, width=width)


def test_dataset_bad_arguments():
    with pytest.raises(ValueError, match="length"):
        SyntheticMVSDataset(-1, height=32, width=32)
    with pytest.raises(ValueError, match="num_depth"):
        SyntheticMVSDataset(1, height=32, width=32, num_depth=1)
    ds = SyntheticMVSDataset(2, height=32, width=32, num_views=2, num_depth=8)
    with pytest.raises(IndexError, match="index"):
        ds[2]
    with pytest.raises(TypeError, match="index"):
        ds["0"]
