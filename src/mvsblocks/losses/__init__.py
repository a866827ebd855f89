"""Depth losses: masked smooth-L1, DDR-Net's clamp-refined loss and the multi-stage loss."""

from mvsblocks.losses.clamp_refined import ClampRefinedDepthLoss, clamp_refined_depth
from mvsblocks.losses.masked import masked_smooth_l1
from mvsblocks.losses.multistage import MultiStageDepthLoss, cas_mvsnet_loss, refined_depths
from mvsblocks.losses.numerics import valid_depth_mask

__all__ = [
    "ClampRefinedDepthLoss",
    "MultiStageDepthLoss",
    "cas_mvsnet_loss",
    "clamp_refined_depth",
    "masked_smooth_l1",
    "refined_depths",
    "valid_depth_mask",
]
