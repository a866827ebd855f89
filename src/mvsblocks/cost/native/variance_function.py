"""Training on the one-pass kernel: the variance cost volume as an autograd Function that stores no grid.

Forward writes the variance, the mean and a one-byte mask of the samples the clamp passes in one pass
(:func:`~mvsblocks.cost.native.warp_variance.warp_variance_`). Backward, with ``V`` views,
``dVar / dx_v = 2 (x_v - mean) / V`` where the clamp passed:
:func:`~mvsblocks.cost.native.warp_variance.warp_variance_backward` sums the reference's gradient over
depth and scatters each source's back through its bilinear samples, recomputing the grid and the samples
instead of storing either. Hypotheses and projections get no gradient (as in
:class:`mvsblocks.cost.variance_function.VarianceCostFunction`, the PyTorch twin it is tested against).
"""

from __future__ import annotations

import torch
from torch.autograd.function import once_differentiable

from mvsblocks.cost.native.warp_variance import NativeVarianceInputs, warp_variance_, warp_variance_backward

__all__ = ["NativeVarianceFunction", "native_variance_autograd"]


class NativeVarianceFunction(torch.autograd.Function):
    """``Var`` of ``features (B, V, C, H, W)`` over the views at ``hypotheses``; see the module docstring.

    Call it through :func:`native_variance_autograd`.
    """

    @staticmethod
    def forward(ctx, features: torch.Tensor, inputs: NativeVarianceInputs, hypotheses: torch.Tensor) -> torch.Tensor:
        B, _, C, H, W = features.shape
        D = hypotheses.shape[1]
        out = torch.empty(B, C, D, H, W, memory_format=torch.channels_last_3d)
        mean = torch.empty_like(out)
        unclamped = torch.empty_like(out, dtype=torch.bool)  # where the clamp passes the gradient
        warp_variance_(inputs, hypotheses, out, mean=mean, unclamped=unclamped)
        ctx.inputs, ctx.dtype = inputs, features.dtype
        ctx.save_for_backward(unclamped, mean, hypotheses)
        return out

    @staticmethod
    @once_differentiable
    def backward(ctx, grad: torch.Tensor):
        unclamped, mean, hypotheses = ctx.saved_tensors
        scale = 2.0 / ctx.inputs.features.shape[1]  # applied to the reduced gradients, not to the volume
        if grad.dtype != mean.dtype or grad.stride() != mean.stride():  # the kernel reads it in the mean's layout
            grad = torch.empty_like(mean).copy_(grad)
        grads = warp_variance_backward(ctx.inputs, hypotheses, grad, mean, unclamped).mul_(scale)
        return grads.to(ctx.dtype), None, None


def native_variance_autograd(
    features: torch.Tensor, inputs: NativeVarianceInputs, hypotheses: torch.Tensor
) -> torch.Tensor:
    """The variance volume ``(B, C, D, H, W)`` (``channels_last_3d``, float32), differentiable in ``features``.

    Args:
        features: ``(B, V, C, H, W)`` on the CPU, view 0 the reference.
        inputs: :meth:`~mvsblocks.cost.native.warp_variance.NativeVarianceInputs.prepare` of ``features`` and
            the sources' grid maps.
        hypotheses: ``(B, D)`` or ``(B, D, H, W)``; they get no gradient.

    Example:
        >>> from mvsblocks.cost.native import native_warp_available
        >>> from mvsblocks.cost.volume import prepare_cost_volume
        >>> P = torch.eye(4).repeat(1, 2, 1, 1)
        >>> P[..., :3, :3] = torch.tensor([[8.0, 0, 3.5], [0, 8, 3.5], [0, 0, 1]])
        >>> feats = torch.rand(1, 2, 4, 8, 8, requires_grad=True)
        >>> inputs = prepare_cost_volume(feats, P, native=True).native
        >>> if native_warp_available():
        ...     native_variance_autograd(feats, inputs, torch.tensor([[1.0, 2.0]])).sum().backward()
        ...     assert feats.grad.shape == feats.shape
    """
    return NativeVarianceFunction.apply(features, inputs, hypotheses)
