"""The variance cost volume in one pass over the sources (C++): warp and aggregate at once, and its gradient.

:func:`warp_variance_` writes ``Var`` of the reference and every source view sampled at every
hypothesis straight into its output: each sample is added into the pixel's running sum and sum of
squares (:file:`warp_variance.cpp`), so no warped volume, sampling grid or repeated reference is stored.
It reads the features channels-last (one contiguous ``C``-vector per bilinear corner) and writes a
``channels_last_3d`` volume (or a window of one), the layout the 3D convolutions take.

Its arithmetic is the official code's, operation by operation (see the source's header): the same grid,
``grid_sample``'s bilinear weights and sum order, the out-of-place variance formula; it equals
:func:`mvsblocks.cost.cost_volume` (PyTorch's ``grid_sample`` path, the reference it is tested against) to
float rounding. With ``aggregation="view_weighted_variance"`` it builds
:func:`mvsblocks.cost.view_weighted_variance_aggregation` the same way (each pixel's samples of every source
kept in a small buffer for the weights). :func:`warp_variance_backward` is the variance's gradient for
training (see :mod:`mvsblocks.cost.native.variance_function`). Where no C++ compiler is available
:func:`native_warp_available` is ``False`` and the cost volume keeps its PyTorch path;
``MVSBLOCKS_NATIVE_KERNELS=0`` turns the kernel off.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path
from typing import NamedTuple, Optional

import torch

from mvsblocks.cost.native.build import load_kernel_library, run_split
from mvsblocks.cost.weighted_variance import VIEW_TEMPERATURE

__all__ = [
    "NATIVE_AGGREGATIONS",
    "SOURCE",
    "NativeVarianceInputs",
    "channels_last_planes",
    "native_warp_available",
    "warp_variance_",
    "warp_variance_backward",
]

#: the kernel's C++ source (built on first use by :func:`mvsblocks.cost.native.build.load_kernel_library`)
SOURCE = Path(__file__).with_name("warp_variance.cpp")

_I64, _F32, _PTR = ctypes.c_int64, ctypes.c_float, ctypes.c_void_p
_ARGTYPES = {
    "mvs_warp_variance_rows": [_PTR, _I64, _PTR, _I64, _PTR, _I64, _PTR, _PTR, _I64, _I64, _I64, _PTR, _I64, _I64,
                               _PTR, _PTR, *([_I64] * 7), _F32, _F32, _F32, _I64, _F32, _I64, _I64],
    "mvs_warp_variance_backward": [_PTR, _I64, _PTR, _I64, _PTR, _PTR, _I64, _I64, _I64, _PTR, _PTR, _PTR, _I64,
                                   _I64, _PTR, _I64, *([_I64] * 8), _F32, _F32, _F32, _I64, _I64],
    "mvs_variance_reference_grad": [_PTR, _I64, _PTR, _PTR, _PTR, _I64, _I64, _PTR, _I64, *([_I64] * 4), _I64, _I64],
}  # fmt: skip

#: the aggregations the kernel builds (``view_weighted_variance`` without autograd only)
NATIVE_AGGREGATIONS = ("variance", "view_weighted_variance")


def _function(name: str = "mvs_warp_variance_rows"):
    if os.environ.get("MVSBLOCKS_NATIVE_KERNELS", "1") == "0":
        return None
    library = load_kernel_library(SOURCE)
    if library is None:
        return None
    function = getattr(library, name)
    function.argtypes, function.restype = _ARGTYPES[name], ctypes.c_int
    return function


def native_warp_available() -> bool:
    """Whether the one-pass kernel runs here (built, or buildable now, and not turned off).

    Example:
        >>> isinstance(native_warp_available(), bool)
        True
    """
    return _function() is not None


class NativeVarianceInputs(NamedTuple):
    """The kernel's inputs shared by every depth chunk of one cost volume (made by :meth:`prepare`).

    Attributes:
        features: ``(B, V, C, H, W)`` float32 whose views are channels-last (``stride(2) == 1``,
            ``stride(4) == C``, ``stride(3) == W C``): the caller's tensor when it is laid out so, else one copy.
        rays: the ``V - 1`` sources' ``(B, 3, H*W)`` ``M p`` (:class:`~mvsblocks.geometry.GridMaps`, not copied).
        translation: ``(B, V - 1, 3)`` ``t`` per source.
        half_size: ``((W_src - 1) / 2, (H_src - 1) / 2)``.
    """

    features: torch.Tensor
    rays: tuple[torch.Tensor, ...]
    translation: torch.Tensor
    half_size: tuple[float, float]

    @classmethod
    def prepare(cls, features: torch.Tensor, maps: tuple) -> NativeVarianceInputs:
        """From ``features (B, V, C, H, W)`` (view 0 the reference) and the ``V - 1`` sources' grid maps."""
        features = features.detach().float()
        if not _channels_innermost(features, 2):  # every view (B, C, H, W) channels-last
            features = features.permute(0, 1, 3, 4, 2).contiguous().permute(0, 1, 4, 2, 3)
        rays = tuple(m.rays.detach().float().contiguous() for m in maps)
        translation = torch.stack([m.translation.detach().float()[..., 0] for m in maps], 1).contiguous()
        return cls(features, rays, translation, maps[0].half_size)


def _channels_innermost(tensor: torch.Tensor, channel_dim: int) -> bool:
    """Whether ``tensor (..., H, W)`` with channels at ``channel_dim`` stores each ``(H, W, C)`` plane channels-last."""
    C, W = tensor.shape[channel_dim], tensor.shape[-1]
    return (
        (C == 1 or tensor.stride(channel_dim) == 1)
        and (W == 1 or tensor.stride(-1) == C)
        and tensor.stride(-2) == W * C
    )


def channels_last_planes(volume: torch.Tensor) -> bool:
    """Whether ``volume (B, C, D, H, W)``'s planes are channels-last (``C`` innermost, then ``W``, then ``H``).

    Example:
        >>> v = torch.empty(1, 4, 2, 3, 5)
        >>> channels_last_planes(v), channels_last_planes(v.contiguous(memory_format=torch.channels_last_3d))
        (False, True)
    """
    return _channels_innermost(volume, 1)


def _depth_strides(hypotheses: torch.Tensor, batch: int, size: tuple[int, int]) -> tuple[torch.Tensor, int, int, int]:
    """Hypotheses as float32 with ``(b, d, k)`` strides: ``k`` is 0 for planes ``(B, D)``."""
    planes = hypotheses.dim() == 2 and hypotheses.shape[0] == batch
    per_pixel = (
        hypotheses.dim() == 4 and tuple(hypotheses.shape[::2]) == (batch, size[0]) and hypotheses.shape[3] == size[1]
    )
    if not (planes or per_pixel) or hypotheses.shape[1] < 1 or hypotheses.device.type != "cpu":
        raise ValueError(f"`hypotheses` must be CPU (B, D) or (B, D, H, W) with (B, H, W)={(batch, *size)}, got "
                         f"{tuple(hypotheses.shape)} on {hypotheses.device}")  # fmt: skip
    depth = hypotheses.detach().float()
    if depth.dim() == 2:
        return depth, depth.stride(0), depth.stride(1), 0
    if depth.stride(-1) == 0 and depth.stride(-2) == 0:  # planes expanded over the pixels
        return depth, depth.stride(0), depth.stride(1), 0
    if depth.stride(-1) != 1 or depth.stride(-2) != size[1]:
        depth = depth.contiguous()
    return depth, depth.stride(0), depth.stride(1), 1


def warp_variance_(
    inputs: NativeVarianceInputs,
    hypotheses: torch.Tensor,
    out: torch.Tensor,
    eps: float = 1e-6,
    mean: Optional[torch.Tensor] = None,
    unclamped: Optional[torch.Tensor] = None,
    aggregation: str = "variance",
    temperature: float = VIEW_TEMPERATURE,
) -> torch.Tensor:
    """Write the variance volume of ``hypotheses`` into ``out``; returns ``out`` (no autograd, CPU float32).

    Args:
        inputs: from :meth:`NativeVarianceInputs.prepare`.
        hypotheses: ``(B, D)`` planes or ``(B, D, H, W)`` per-pixel depths.
        out: ``(B, C, D, H, W)`` float32 whose planes are channels-last (``out.stride(1) == 1``,
            ``stride(4) == C``, ``stride(3) == W C``), e.g. a ``channels_last_3d`` tensor or a depth slice of one.
        eps: the minimal depth in front of a source camera (as :func:`mvsblocks.geometry.homography_grid`).
        mean, unclamped: float32 and bool tensors laid out like ``out`` that receive the mean over the views
            and where the variance was not negative before the clamp (training keeps both for its backward,
            :mod:`mvsblocks.cost.native.variance_function`); both or neither, and only for the variance.
        aggregation: ``"variance"`` or ``"view_weighted_variance"``
            (:func:`mvsblocks.cost.view_weighted_variance_aggregation`, with ``temperature``).

    Raises:
        RuntimeError: the kernel is unavailable (check :func:`native_warp_available` first).
        ValueError: ``out`` is not float32 on the CPU with channels-last planes of the right shape.
    """
    if aggregation not in NATIVE_AGGREGATIONS or (aggregation != "variance" and mean is not None):
        raise ValueError(f"`aggregation` must be one of {NATIVE_AGGREGATIONS} (mean and mask: variance only), "
                         f"got {aggregation!r}")  # fmt: skip
    function = _function()
    if function is None:
        raise RuntimeError("the native warp kernel is unavailable here; use mvsblocks.cost.cost_volume")
    B, V, C, H, W = inputs.features.shape
    S, Hs, Ws = V - 1, H, W  # sources share the reference's size (the cost volume's rule)
    D = hypotheses.shape[1]
    right_shape = out.dim() == 5 and tuple(out.shape) == (B, C, D, H, W)
    if (mean is None) != (unclamped is None):
        raise ValueError("`mean` and `unclamped` go together: give both or neither")
    if mean is not None and (mean.stride() != out.stride() or unclamped.stride() != out.stride()):
        raise ValueError(f"`mean` and `unclamped` must be laid out like `out` (strides {out.stride()}), got "
                         f"{mean.stride()} and {unclamped.stride()}")  # fmt: skip
    if out.dtype != torch.float32 or out.device.type != "cpu" or not right_shape or not channels_last_planes(out):
        raise ValueError(
            f"`out` must be a CPU float32 (B, C, D, H, W)={(B, C, D, H, W)} tensor with channels-last planes, got "
            f"{out.dtype} {tuple(out.shape)} with strides {out.stride()}"
        )
    depth, dep_sb, dep_sd, dep_sk = _depth_strides(hypotheses, B, (H, W))
    features, rays, trans = inputs.features, inputs.rays, inputs.translation
    sources = (_PTR * S)(*[features[:, v].data_ptr() for v in range(1, V)])
    ray_pointers = (_PTR * S)(*[r.data_ptr() for r in rays])
    fixed = (
        features.data_ptr(), features.stride(0), sources, features.stride(0), ray_pointers, rays[0].stride(0),
        trans.data_ptr(), depth.data_ptr(), dep_sb, dep_sd, dep_sk, out.data_ptr(), out.stride(0), out.stride(2),
        None if mean is None else mean.data_ptr(), None if unclamped is None else unclamped.data_ptr(),
        S, C, H, W, Hs, Ws, D, inputs.half_size[0], inputs.half_size[1], eps,
        int(aggregation == "view_weighted_variance"), temperature,
    )  # fmt: skip
    with torch.profiler.record_function("native warp+variance"):
        run_split(lambda begin, end: function(*fixed, begin, end), B * D * H, min_per_thread=8)
    return out


def warp_variance_backward(
    inputs: NativeVarianceInputs,
    hypotheses: torch.Tensor,
    grad: torch.Tensor,
    mean: torch.Tensor,
    unclamped: torch.Tensor,
    eps: float = 1e-6,
) -> torch.Tensor:
    """The features' gradient of :func:`warp_variance_`'s volume, without the factor ``2 / V``: ``(B, V, C, H, W)``.

    With ``g`` the incoming gradient where the clamp passed it (``unclamped``), the reference gets
    ``Σ_d (ref - mean) g`` and each source ``Σ (x - mean) g`` pushed back through its bilinear samples;
    the grids and the samples are recomputed, never stored.

    Args:
        inputs, hypotheses, eps: as for :func:`warp_variance_`.
        grad, mean, unclamped: ``(B, C, D, H, W)`` with channels-last planes and the same strides (the mean
            and the mask from :func:`warp_variance_`).

    Returns:
        Channels-last per view, float32.
    """
    function = _function("mvs_warp_variance_backward")
    reference = _function("mvs_variance_reference_grad")
    if function is None or reference is None:
        raise RuntimeError("the native warp kernel is unavailable here; use mvsblocks.cost.cost_volume")
    B, V, C, H, W = inputs.features.shape
    S, D = V - 1, hypotheses.shape[1]
    same = grad.stride() == mean.stride() == unclamped.stride()
    if not same or not channels_last_planes(grad) or tuple(grad.shape) != (B, C, D, H, W):
        raise ValueError(f"`grad`, `mean` and `unclamped` must be (B, C, D, H, W)={(B, C, D, H, W)} with the same "
                         f"channels-last planes, got {tuple(grad.shape)} {grad.stride()}")  # fmt: skip
    depth, dep_sb, dep_sd, dep_sk = _depth_strides(hypotheses, B, (H, W))
    features, rays, trans = inputs.features, inputs.rays, inputs.translation
    grads = torch.zeros(B, V, H, W, C).permute(0, 1, 4, 2, 3)
    masks = (grad.data_ptr(), mean.data_ptr(), unclamped.data_ptr(), grad.stride(0), grad.stride(2))
    fixed = (
        (_PTR * S)(*[features[:, v].data_ptr() for v in range(1, V)]), features.stride(0),
        (_PTR * S)(*[r.data_ptr() for r in rays]), rays[0].stride(0), trans.data_ptr(),
        depth.data_ptr(), dep_sb, dep_sd, dep_sk, *masks,
        (_PTR * S)(*[grads[:, v].data_ptr() for v in range(1, V)]), grads.stride(0),
        B, S, C, H, W, H, W, D, inputs.half_size[0], inputs.half_size[1], eps,
    )  # fmt: skip
    ref_args = (features.data_ptr(), features.stride(0), *masks, grads.data_ptr(), grads.stride(0), C, H, W, D)
    with torch.profiler.record_function("native warp+variance backward"):
        run_split(lambda begin, end: function(*fixed, begin, end), S * B)
        run_split(lambda begin, end: reference(*ref_args, begin, end), B * H, min_per_thread=8)
    return grads
