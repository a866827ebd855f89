"""Data: the MVS datasets (DTU/CasMVSNet folders, analytic synthetic scenes) and their batches.

The file formats are :mod:`mvsblocks.data.io`; the renderer is :mod:`mvsblocks.data.synthetic`.
"""

from mvsblocks.data.batches import CAMERA_FORMS, as_cameras, as_casmvsnet, collate_mvs
from mvsblocks.data.mvs_dataset import MVSDataset, make_depth_values
from mvsblocks.data.synthetic import SyntheticMVSDataset

__all__ = [
    "CAMERA_FORMS",
    "MVSDataset",
    "SyntheticMVSDataset",
    "as_cameras",
    "as_casmvsnet",
    "collate_mvs",
    "make_depth_values",
]
