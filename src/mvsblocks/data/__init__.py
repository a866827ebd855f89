"""Data: analytic synthetic scenes, DTU/CasMVSNet and COLMAP IO, and MVS datasets."""

from mvsblocks.data.mvs_dataset import MVSDataset, make_depth_values, stride_sample
from mvsblocks.data.synthetic import SyntheticMVSDataset, SyntheticSample, make_sample

__all__ = [
    "MVSDataset",
    "SyntheticMVSDataset",
    "SyntheticSample",
    "make_depth_values",
    "make_sample",
    "stride_sample",
]
