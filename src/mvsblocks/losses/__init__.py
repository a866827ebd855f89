"""Depth losses: masked smooth-L1, DDR-Net's clamp-refined loss and the multi-stage loss."""

from mvsblocks.losses.clamp_refined import ClampRefinedDepthLoss, clamp_refined_depth
from mvsblocks.losses.masked import masked_smooth_l1
from mvsblocks.losses.multistage import MultiStageDepthLoss, cas_mvsnet_loss, ddr_loss, stage_keys
from mvsblocks.losses.numerics import accumulation_dtype, valid_depth_mask

__all__ = [
    "ClampRefinedDepthLoss",
    "MultiStageDepthLoss",
    "accumulation_dtype",
    "cas_mvsnet_loss",
    "clamp_refined_depth",
    "ddr_loss",
    "masked_smooth_l1",
    "stage_keys",
    "valid_depth_mask",
]
