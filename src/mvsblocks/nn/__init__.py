"""Network blocks: ConvNormAct layers, the FPN feature net, the 3D U-Net regulariser, and their kernels."""

from mvsblocks.nn.fpn import FeaturePyramid
from mvsblocks.nn.kernels import KERNEL_MODES, set_kernels
from mvsblocks.nn.layers import (
    ConvNormAct2d,
    ConvNormAct3d,
    ConvNormActNd,
    ConvTransposeNormAct2d,
    ConvTransposeNormAct3d,
    LayerFactory,
)
from mvsblocks.nn.unet3d import CostRegularizer3d

__all__ = [
    "KERNEL_MODES",
    "ConvNormAct2d",
    "ConvNormAct3d",
    "ConvNormActNd",
    "ConvTransposeNormAct2d",
    "ConvTransposeNormAct3d",
    "CostRegularizer3d",
    "FeaturePyramid",
    "LayerFactory",
    "set_kernels",
]
