"""Depth regression: soft-argmin (paper Eq. 3) and the photometric confidence."""

from mvsblocks.regression.confidence import photometric_confidence
from mvsblocks.regression.soft_argmin import INPUTS, SoftArgmin, SoftArgminOutput, depth_regression, soft_argmin

__all__ = [
    "INPUTS",
    "SoftArgmin",
    "SoftArgminOutput",
    "depth_regression",
    "photometric_confidence",
    "soft_argmin",
]
