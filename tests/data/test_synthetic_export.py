"""write_synthetic_scenes (mvsblocks.data.synthetic.export): the scenes read back through MVSDataset."""

import pytest
import torch

from mvsblocks.data import MVSDataset
from mvsblocks.data.synthetic import SyntheticMVSDataset, write_synthetic_scenes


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
