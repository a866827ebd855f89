"""Data: the MVS dataset of DTU/CasMVSNet folders, and the batches every dataset gives.

The file formats are :mod:`mvsblocks.io`; the renderer and its dataset of analytic scenes are
:mod:`mvsblocks.synthetic` (:class:`~mvsblocks.synthetic.SyntheticMVSDataset`).
"""

from mvsblocks.data.batches import CAMERA_FORMS, as_cameras, as_casmvsnet, collate_mvs
from mvsblocks.data.mvs_dataset import MVSDataset, make_depth_values

__all__ = [
    "CAMERA_FORMS",
    "MVSDataset",
    "as_cameras",
    "as_casmvsnet",
    "collate_mvs",
    "make_depth_values",
]
