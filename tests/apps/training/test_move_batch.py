"""move_batch moves every tensor of a batch, in either camera form, and leaves the rest as it is."""

import torch

from mvsblocks.apps.training.validation import move_batch
from mvsblocks.data import collate_mvs
from mvsblocks.geometry import Cameras
from mvsblocks.synthetic import SyntheticMVSDataset


def test_move_batch_moves_cameras_and_the_casmvsnet_dict():
    options = {"num_views": 2, "height": 32, "width": 32, "num_depth": 4}
    for form in ("casmvsnet", "cameras"):
        batch = collate_mvs([SyntheticMVSDataset(1, camera_form=form, **options)[0]])
        batch["note"] = "kept"
        moved = move_batch(batch, torch.device("meta"))
        assert moved["imgs"].device.type == "meta" and moved["note"] == "kept"
        if form == "cameras":
            assert isinstance(moved["cameras"], Cameras) and moved["cameras"].extrinsics.device.type == "meta"
        else:
            assert all(v.device.type == "meta" for v in moved["proj_matrices"].values())
