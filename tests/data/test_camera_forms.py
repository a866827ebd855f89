"""The datasets give Cameras or the CasMVSNet dict; both forms describe the same cameras.

Oracle: the same item read in both forms, compared through the adapters of mvsblocks.geometry.cameras
(each stage's K is the image K scaled by the stage's resolution, the extrinsics are shared).
"""

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader, default_collate

from mvsblocks.data import MVSDataset, as_cameras, as_casmvsnet, collate_mvs
from mvsblocks.geometry import Cameras
from mvsblocks.io import write_eval_layout
from mvsblocks.synthetic import SyntheticMVSDataset
from mvsblocks.validation import ChoiceError

OPTIONS = {"num_views": 3, "height": 32, "width": 32, "num_depth": 16}


@pytest.fixture(scope="module")
def items():
    """Two synthetic items rendered in each form: ``{"casmvsnet": [...], "cameras": [...]}``."""
    return {
        form: [SyntheticMVSDataset(2, seed=3, **OPTIONS, camera_form=form)[i] for i in range(2)]
        for form in ("casmvsnet", "cameras")
    }


def test_synthetic_items_in_both_forms_hold_the_same_cameras(items):
    item = items["cameras"][0]
    assert isinstance(item["cameras"], Cameras) and "proj_matrices" not in item
    assert item["cameras"].intrinsics.shape == (1, 3, 3, 3) and item["cameras"].intrinsics.dtype == torch.float32
    batch = collate_mvs(items["cameras"])
    reference = default_collate(items["casmvsnet"])
    assert batch["cameras"].batch_size == 2
    torch.testing.assert_close(batch["imgs"], reference["imgs"], rtol=0, atol=0)
    converted = as_casmvsnet(batch)
    assert "cameras" not in converted and set(converted["proj_matrices"]) == {"stage1", "stage2", "stage3"}
    for stage, value in reference["proj_matrices"].items():
        torch.testing.assert_close(converted["proj_matrices"][stage], value, rtol=1e-6, atol=1e-5)
    back = as_cameras(reference)["cameras"]
    torch.testing.assert_close(back.intrinsics, batch["cameras"].intrinsics, rtol=1e-6, atol=1e-5)
    torch.testing.assert_close(back.extrinsics, batch["cameras"].extrinsics, rtol=0, atol=0)


def test_collate_mvs_of_the_dict_form_is_the_default_collate(items):
    ours, default = collate_mvs(items["casmvsnet"]), default_collate(items["casmvsnet"])
    assert ours.keys() == default.keys()
    for stage in default["proj_matrices"]:
        assert torch.equal(ours["proj_matrices"][stage], default["proj_matrices"][stage])


def test_a_data_loader_batches_cameras_with_collate_mvs(items):
    batches = list(DataLoader(items["cameras"] * 2 + items["cameras"][:1], batch_size=2, collate_fn=collate_mvs))
    assert [b["cameras"].batch_size for b in batches] == [2, 2, 1]
    assert torch.equal(batches[2]["cameras"].intrinsics, items["cameras"][0]["cameras"].intrinsics)


def test_the_folder_dataset_gives_cameras_at_the_image_resolution(tmp_path):
    K = np.array([[40.0, 0, 47.5], [0, 40, 31.5], [0, 0, 1]])
    E = np.stack([np.eye(4)] * 3)
    E[:, 0, 3] = [0.0, -1.0, -2.0]
    write_eval_layout(tmp_path, "toy", np.zeros((3, 64, 96, 3)), np.stack([K] * 3), E, 5.0, 0.1, 32)
    options = {"num_views": 3, "num_depth": 32, "interval_scale": 1.0}
    cams = MVSDataset(tmp_path, "eval", ["toy"], **options, camera_form="cameras")[0]["cameras"]
    layout = MVSDataset(tmp_path, "eval", ["toy"], **options)[0]["proj_matrices"]
    torch.testing.assert_close(cams.intrinsics[0], torch.from_numpy(K).float().expand(3, 3, 3))
    assert torch.equal(cams.intrinsics[0], layout["stage3"][:, 1, :3, :3])
    assert torch.equal(cams.extrinsics[0], layout["stage1"][:, 0])
    torch.testing.assert_close(cams.scaled(0.25).intrinsics[0], layout["stage1"][:, 1, :3, :3])


def test_an_unknown_camera_form_is_refused_naming_it(tmp_path):
    with pytest.raises(ChoiceError, match="`camera_form` must be one of") as caught:
        SyntheticMVSDataset(1, camera_form="kE")
    assert caught.value.argument == "camera_form"
    with pytest.raises(ValueError, match="camera_form"):
        MVSDataset(tmp_path, "eval", camera_form="projection")


def test_the_network_gives_the_same_depth_from_either_form(items):
    from mvsblocks.models import DDRNet, DDRNetConfig

    batch = collate_mvs(items["cameras"])
    torch.manual_seed(0)
    model = DDRNet(DDRNetConfig(num_hypotheses=(16, 8, 8))).eval()
    casmvsnet = as_casmvsnet(batch)
    with torch.no_grad():
        from_cameras = model(batch["imgs"], batch["cameras"], batch["depth_values"])
        from_dict = model(casmvsnet["imgs"], casmvsnet["proj_matrices"], casmvsnet["depth_values"])
    torch.testing.assert_close(from_cameras["depth"], from_dict["depth"], rtol=0, atol=0)
