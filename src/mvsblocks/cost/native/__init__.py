"""Native (C++) kernels, built on first use with the system compiler: see :mod:`mvsblocks.cost.native.build`."""

from mvsblocks.cost.native.build import cache_dir, find_compiler, load_kernel_library
from mvsblocks.cost.native.warp_variance import NativeVarianceInputs, native_warp_available, warp_variance_

__all__ = [
    "NativeVarianceInputs",
    "cache_dir",
    "find_compiler",
    "load_kernel_library",
    "native_warp_available",
    "warp_variance_",
]
