"""mvsblocks: composable PyTorch building blocks for learning-based multi-view stereo (DDR-Net)."""

from mvsblocks.cost import CostVolume, cost_volume
from mvsblocks.geometry import Cameras, DifferentiableHomography, homography_warp, homography_warp_with_mask
from mvsblocks.losses import (
    ClampRefinedDepthLoss,
    MultiStageDepthLoss,
    cas_mvsnet_loss,
    clamp_refined_depth,
    refined_depths,
)
from mvsblocks.models import DDRNet, DDRNetConfig, DepthStage, load_official_checkpoint
from mvsblocks.ranges import (
    REM,
    SAMPLERS,
    DepthRangeSampler,
    FixedRange,
    FullRange,
    LearnedRange,
    RangeEstimationModule,
    RelativeRange,
    SceneRange,
    VarianceRange,
    make_sampler,
    register_sampler,
)
from mvsblocks.regression import SoftArgmin, depth_regression, photometric_confidence, soft_argmin

__version__ = "0.1.0"

__all__ = [
    "REM",
    "SAMPLERS",
    "Cameras",
    "ClampRefinedDepthLoss",
    "CostVolume",
    "DDRNet",
    "DDRNetConfig",
    "DepthRangeSampler",
    "DepthStage",
    "DifferentiableHomography",
    "FixedRange",
    "FullRange",
    "LearnedRange",
    "MultiStageDepthLoss",
    "RangeEstimationModule",
    "RelativeRange",
    "SceneRange",
    "SoftArgmin",
    "VarianceRange",
    "__version__",
    "cas_mvsnet_loss",
    "clamp_refined_depth",
    "cost_volume",
    "depth_regression",
    "homography_warp",
    "homography_warp_with_mask",
    "load_official_checkpoint",
    "make_sampler",
    "photometric_confidence",
    "refined_depths",
    "register_sampler",
    "soft_argmin",
]
