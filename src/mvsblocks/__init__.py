"""mvsblocks: composable PyTorch building blocks for learning-based multi-view stereo (DDR-Net)."""

from mvsblocks.cost import CostVolume, cost_volume
from mvsblocks.geometry import Cameras, DifferentiableHomography, homography_warp
from mvsblocks.losses import (
    ClampRefinedDepthLoss,
    MultiStageDepthLoss,
    cas_mvsnet_loss,
    clamp_refined_depth,
    ddr_loss,
)
from mvsblocks.models import DDRNet, DDRNetConfig, load_official_checkpoint
from mvsblocks.ranges import (
    REM,
    FixedRange,
    FullRange,
    LearnedRange,
    RangeEstimationModule,
    SceneRange,
    VarianceRange,
)
from mvsblocks.regression import SoftArgmin, photometric_confidence, soft_argmin

__version__ = "0.1.0"

__all__ = [
    "REM",
    "Cameras",
    "ClampRefinedDepthLoss",
    "CostVolume",
    "DDRNet",
    "DDRNetConfig",
    "DifferentiableHomography",
    "FixedRange",
    "FullRange",
    "LearnedRange",
    "MultiStageDepthLoss",
    "RangeEstimationModule",
    "SceneRange",
    "SoftArgmin",
    "VarianceRange",
    "__version__",
    "cas_mvsnet_loss",
    "clamp_refined_depth",
    "cost_volume",
    "ddr_loss",
    "homography_warp",
    "load_official_checkpoint",
    "photometric_confidence",
    "soft_argmin",
]
