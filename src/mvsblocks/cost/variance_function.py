"""Training: the variance cost volume as one autograd Function with a hand-written backward.

The out-of-place variance (:func:`mvsblocks.cost.variance_aggregation` under autograd) keeps every
warped source volume, the running sums and their squares in the autograd graph. This Function builds
the volume in place (with the out-of-place formula's rounding, so training's volumes are unchanged) and
keeps only what its backward needs: the sampling grids (2 values per sample instead of ``C``), the mean
volume and a one-byte mask of the unclamped samples.

Gradient: with ``V`` views ``x_v`` (the reference broadcast over depth, then the warped sources) and
``Var = Σ x_v² / V - mean²``, ``dVar / dx_v = 2 (x_v - mean) / V`` where ``Var >= 0`` before the
clamp at 0 (0 where rounding made it negative and the clamp is active). The reference's gradient is
summed over depth; each source's is pushed back through its bilinear sampling (the warped source is
sampled again in backward, one view at a time). Neither the grids nor, through them, the hypotheses
or projections get a gradient.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import torch
from torch.autograd.function import once_differentiable

from mvsblocks.geometry.homography import sample_source_view

__all__ = ["VarianceCostFunction", "variance_cost_volume_autograd"]


def _sampling_backward(
    grad_warped: torch.Tensor, source: torch.Tensor, grid: torch.Tensor, align_corners: bool
) -> torch.Tensor:
    """The gradient of :func:`mvsblocks.geometry.homography.sample_source_view` for the source only."""
    B, C, D, H, W = grad_warped.shape
    grad_source, _ = torch.ops.aten.grid_sampler_2d_backward(
        grad_warped.reshape(B, C, D * H, W),
        source,
        grid.reshape(B, D * H, W, 2),
        0,  # bilinear
        0,  # zero padding
        align_corners,
        [True, False],  # no gradient for the grid
    )
    return grad_source


def _variance_and_mean(
    ref: torch.Tensor, warped: Iterator[torch.Tensor], num_views: int, out: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(Σx²/V - (Σx/V)², Σx/V)`` (not clamped), in place into ``out`` and the first warped volume.

    The out-of-place formula of :func:`mvsblocks.cost.variance_aggregation` (the autograd path's),
    with its rounding: training reproduces its volumes bitwise. ``x * x`` is squared and added in two
    passes (``addcmul_`` would fuse them into one rounding).
    """
    first = next(warped)
    square_sum = torch.mul(first, first, out=out).add_(ref * ref)
    total = first.add_(ref)
    spare = None
    for volume in warped:
        total += volume
        square_sum += volume.mul_(volume)
        spare = volume
    mean = total.div_(num_views)
    mean_square = torch.mul(mean, mean, out=spare) if spare is not None else mean * mean
    return square_sum.div_(num_views).sub_(mean_square), mean


class VarianceCostFunction(torch.autograd.Function):
    """``Var`` of the reference and the sources sampled at ``grids``; see the module docstring.

    Call it through :func:`variance_cost_volume_autograd`:
    ``VarianceCostFunction.apply((align_corners, memory_format), ref, *sources, *grids)``.
    """

    @staticmethod
    def forward(ctx, settings: tuple, ref: torch.Tensor, *tensors: torch.Tensor) -> torch.Tensor:
        align_corners, memory_format = settings
        count = len(tensors) // 2
        sources, grids = tensors[:count], tensors[count:]
        dtype = grids[0].dtype
        B, C = ref.shape[:2]
        D, H, W = grids[0].shape[1:4]
        num_views = count + 1
        with torch.autocast(ref.device.type, enabled=False):
            reference = ref.to(dtype).unsqueeze(2)  # (B, C, 1, H, W), broadcast over depth
            out = torch.empty(B, C, D, H, W, dtype=dtype, device=ref.device, memory_format=memory_format)
            warped = (sample_source_view(src, grid, align_corners) for src, grid in zip(sources, grids))
            raw, mean = _variance_and_mean(reference, warped, num_views, out)
            unclamped = raw >= 0  # where the clamp passes the gradient, as autograd's clamp does
        ctx.settings = (align_corners, count)
        ctx.save_for_backward(unclamped, mean, ref, *sources, *grids)
        return raw.clamp_(min=0.0)

    @staticmethod
    @once_differentiable
    def backward(ctx, grad: torch.Tensor):
        positive, mean, ref, *rest = ctx.saved_tensors
        align_corners, count = ctx.settings
        sources, grids = rest[:count], rest[count:]
        scale = 2.0 / (count + 1)  # applied to the reduced gradients, not to the volume
        with torch.autocast(ref.device.type, enabled=False):
            grad = torch.where(positive, grad.to(mean.dtype), 0.0)
            grad_ref = None
            if ctx.needs_input_grad[1]:
                centred = torch.sub(ref.to(mean.dtype).unsqueeze(2), mean).mul_(grad)
                grad_ref = centred.sum(2).mul_(scale).to(ref.dtype)
                del centred
            grad_sources = []
            for index, (source, grid) in enumerate(zip(sources, grids)):
                if not ctx.needs_input_grad[2 + index]:
                    grad_sources.append(None)
                    continue
                samples = source.to(grid.dtype)
                centred = sample_source_view(samples, grid, align_corners).sub_(mean).mul_(grad)
                grad_source = _sampling_backward(centred, samples, grid, align_corners)
                grad_sources.append(grad_source.mul_(scale).to(source.dtype))
                del centred
        return (None, grad_ref, *grad_sources, *([None] * count))


def variance_cost_volume_autograd(
    ref: torch.Tensor,
    sources: Sequence[torch.Tensor],
    grids: Sequence[torch.Tensor],
    align_corners: bool = True,
    memory_format: torch.memory_format = torch.contiguous_format,
) -> torch.Tensor:
    """The variance cost volume, differentiable with respect to the features, for training.

    Equal (to float rounding) to the out-of-place :func:`mvsblocks.cost.variance_aggregation` of the
    reference and ``sample_source_view(source, grid)`` for every source, with less memory: see
    :class:`VarianceCostFunction`. No input checks; no double backward.

    Args:
        ref: reference features ``(B, C, H, W)``.
        sources: the ``V - 1 >= 1`` source features, each ``(B, C, H_s, W_s)``.
        grids: their sampling grids ``(B, D, H, W, 2)`` (e.g. :func:`mvsblocks.geometry.homography_grid`),
            float32 or float64; they get no gradient.
        align_corners: the grids' pixel-centre convention.
        memory_format: the volume's layout, e.g. ``torch.channels_last_3d`` (written in place, no copy).

    Returns:
        ``(B, C, D, H, W)`` in the grids' dtype.

    Example:
        >>> from mvsblocks.geometry.homography_grid import homography_grid
        >>> ref, src = torch.rand(1, 4, 8, 8, requires_grad=True), torch.rand(1, 4, 8, 8, requires_grad=True)
        >>> grid, _ = homography_grid(torch.eye(4)[None], torch.tensor([[1.0, 2.0]]), (8, 8), (8, 8))
        >>> volume = variance_cost_volume_autograd(ref, [src], [grid])
        >>> volume.shape, volume.grad_fn.name()
        (torch.Size([1, 4, 2, 8, 8]), 'VarianceCostFunctionBackward')
    """
    if len(sources) != len(grids) or not sources:
        raise ValueError(f"need one grid per source view and at least one source, got {len(sources)} and {len(grids)}")
    return VarianceCostFunction.apply((align_corners, memory_format), ref, *sources, *grids)
