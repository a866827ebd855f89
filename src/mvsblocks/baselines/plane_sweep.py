"""A classical plane-sweep stereo baseline (no learned weights), built from the library's blocks."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from mvsblocks.cost.volume import cost_volume
from mvsblocks.validation import check_positive_int, check_shape

__all__ = ["plane_sweep"]


def plane_sweep(images: torch.Tensor, proj: torch.Tensor, hypotheses: torch.Tensor, window: int = 5) -> torch.Tensor:
    """Winner-take-all depth from the variance of raw intensities, box-filtered over a window.

    Args:
        images: ``(B, V, C, H, W)``, view 0 the reference.
        proj: ``(B, V, 4, 4)`` projection matrices at the image resolution.
        hypotheses: ``(B, D)`` planes or ``(B, D, H, W)``.
        window: odd side of the box filter that aggregates the cost (1 disables it).

    Returns:
        Depth ``(B, H, W)``: the hypothesis with the lowest aggregated variance.

    Example:
        >>> P = torch.eye(4).repeat(1, 2, 1, 1)
        >>> P[..., :3, :3] = torch.tensor([[40.0, 0, 15.5], [0, 40, 11.5], [0, 0, 1]])
        >>> plane_sweep(torch.rand(1, 1, 3, 24, 32).expand(1, 2, 3, 24, 32), P, torch.tensor([[1.0, 2.0]])).shape
        torch.Size([1, 24, 32])
    """
    check_shape(images, "images", ["B", "V", "C", "H", "W"])
    check_positive_int(window, "window")
    if window % 2 == 0:
        raise ValueError(f"`window` must be odd, got {window}")
    with torch.no_grad():
        cost = cost_volume(images, proj, hypotheses).sum(1)  # (B, D, H, W)
        if window > 1:
            cost = F.avg_pool2d(cost, window, stride=1, padding=window // 2, count_include_pad=False)
        index = cost.argmin(dim=1, keepdim=True)
        planes = hypotheses if hypotheses.dim() == 4 else hypotheses[..., None, None].expand_as(cost)
        return planes.gather(1, index).squeeze(1)
