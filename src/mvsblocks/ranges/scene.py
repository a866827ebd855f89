"""The scene's depth range per batch item, and uniform hypothesis sampling inside a range.

Convention:
    Depth is camera z in scene units. ``depth_values (B, D0)`` is the CasMVSNet initial sweep
    (DTU: 192 planes from 425 mm, 2.5 mm × 1.06 apart). ``Δ0 = (max - min) / D0`` is the official
    "depth interval" that the per-stage ranges are expressed in.
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from mvsblocks.validation import check_floating, check_increasing, check_positive, check_shape

__all__ = ["SceneRange", "uniform_hypotheses"]


class SceneRange(NamedTuple):
    """Per-item depth bounds of the scene.

    Attributes:
        depth_min: ``(B,)`` lower clamp bound of the per-pixel ranges.
        depth_max: ``(B,)`` upper clamp bound.
        interval: ``(B,)`` the base interval ``Δ0`` (float64, as the official code computes it).
        sweep_min: ``(B,)`` start of the first stage's sweep (always per item).
        sweep_max: ``(B,)`` end of the first stage's sweep (always per item).
    """

    depth_min: torch.Tensor
    depth_max: torch.Tensor
    interval: torch.Tensor
    sweep_min: torch.Tensor
    sweep_max: torch.Tensor

    @classmethod
    def from_depth_values(cls, depth_values: torch.Tensor, first_item_only: bool = False) -> SceneRange:
        """Bounds and ``Δ0 = (d[-1] - d[0]) / D0`` from ``depth_values (B, D0)``.

        Args:
            depth_values: ``(B, D0)`` strictly increasing, positive.
            first_item_only: reproduce the official code, which takes ``Δ0`` and the clamp bounds from
                batch item 0 (wrong when the items have different ranges); the default is per item.
                The first stage's sweep is per item either way, as in the official code.

        Raises:
            ValueError: a shape other than ``(B >= 1, D0 >= 2)``, or values that are not finite, positive
                and strictly increasing.

        Example:
            >>> SceneRange.from_depth_values(torch.tensor([[1.0, 2.0, 3.0, 4.0]])).interval
            tensor([0.7500], dtype=torch.float64)
        """
        check_shape(depth_values, "depth_values", ["B", "D"])
        check_floating(depth_values, "depth_values")
        if depth_values.shape[0] < 1 or depth_values.shape[1] < 2:
            raise ValueError(
                f"`depth_values` must hold B >= 1 rows of D0 >= 2 planes, got shape {tuple(depth_values.shape)}"
            )
        check_positive(depth_values, "depth_values")
        check_increasing(depth_values, "depth_values")
        return cls.from_checked(depth_values, first_item_only)

    @classmethod
    def from_checked(cls, depth_values: torch.Tensor, first_item_only: bool = False) -> SceneRange:
        """:meth:`from_depth_values` without its checks, for a caller that checked the values once at its
        boundary (as :class:`mvsblocks.models.DDRNet` does, with one device sync per forward)."""
        values = depth_values[:1].expand_as(depth_values) if first_item_only else depth_values
        lo, hi = values[:, 0], values[:, -1]
        interval = (hi.double() - lo.double()) / depth_values.shape[1]
        return cls(lo, hi, interval, depth_values[:, 0], depth_values[:, -1])

    def view(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(depth_min, depth_max)`` as ``(B, 1, 1)`` for broadcasting against ``(B, H, W)`` maps."""
        return self.depth_min.view(-1, 1, 1), self.depth_max.view(-1, 1, 1)


def uniform_hypotheses(lo: torch.Tensor, hi: torch.Tensor, num: int, inverse: bool = False) -> torch.Tensor:
    """``num`` hypotheses uniformly spaced from ``lo`` to ``hi`` (both included) along a new dim 1.

    Args:
        lo: ``(B,)`` or ``(B, H, W)`` lower bound.
        hi: same shape, upper bound.
        num: ``D`` >= 2 (``D == 1`` gives the centre of the range).
        inverse: space the hypotheses uniformly in inverse depth instead.

    Returns:
        ``(B, D)`` or ``(B, D, H, W)``: ``lo + j (hi - lo) / (D - 1)``.

    Example:
        >>> uniform_hypotheses(torch.tensor([1.0]), torch.tensor([2.0]), 5)
        tensor([[1.0000, 1.2500, 1.5000, 1.7500, 2.0000]])
    """
    shape = (1, num) + (1,) * (lo.dim() - 1)
    steps = torch.arange(num, device=lo.device, dtype=lo.dtype).view(shape)
    if num == 1:
        return ((lo + hi) / 2).unsqueeze(1)
    if inverse:
        inv_lo, inv_hi = 1.0 / lo, 1.0 / hi
        return 1.0 / (inv_lo.unsqueeze(1) + steps * ((inv_hi - inv_lo) / (num - 1)).unsqueeze(1))
    return lo.unsqueeze(1) + steps * ((hi - lo) / (num - 1)).unsqueeze(1)
