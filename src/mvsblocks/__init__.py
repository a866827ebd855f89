"""mvsblocks: composable PyTorch building blocks for learning-based multi-view stereo (DDR-Net)."""

from mvsblocks.cost import CostVolume, cost_volume
from mvsblocks.geometry import Cameras, DifferentiableHomography, homography_warp
from mvsblocks.regression import SoftArgmin, photometric_confidence, soft_argmin

__version__ = "0.1.0"

__all__ = [
    "Cameras",
    "CostVolume",
    "DifferentiableHomography",
    "SoftArgmin",
    "__version__",
    "cost_volume",
    "homography_warp",
    "photometric_confidence",
    "soft_argmin",
]
