"""Network blocks: ConvNormAct layers, the FPN feature net and the 3D U-Net regulariser."""

from mvsblocks.nn.dtypes import cast_to_module, parameter_dtype
from mvsblocks.nn.fpn import FeaturePyramid
from mvsblocks.nn.kernels import KERNEL_MODES, kernel_mode, use_kernels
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
    "cast_to_module",
    "kernel_mode",
    "parameter_dtype",
    "use_kernels",
]
