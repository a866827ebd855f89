"""Range statistics per stage, as in DDR-Net's table of dynamic depth ranges (Table "DDRRatios").

For every stage the range a pixel searched is ``[min_D hypotheses, max_D hypotheses]`` of that stage's
hypotheses, at the stage's resolution: the full scene range at stage 1, and the range the sampler
(REM, fixed or variance) chose for stages 2 and 3. :func:`stage_range_stats` reports its mean length
and the share of valid pixels whose range covers the ground truth, through
:func:`~mvsblocks.metrics.depth.range_stats` (same conventions: non-finite bounds are errors, empty
masks give zeros).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch

from mvsblocks.metrics.depth import RangeStats, range_stats

__all__ = ["hypothesis_bounds", "stage_range_stats"]


def hypothesis_bounds(hypotheses: torch.Tensor, shape: tuple[int, ...]) -> tuple[torch.Tensor, torch.Tensor]:
    """``(lo, hi)`` of shape ``shape = (B, H, W)`` from ``(B, D, H, W)`` or shared ``(B, D)`` hypotheses.

    Example:
        >>> lo, hi = hypothesis_bounds(torch.tensor([[3.0, 1.0, 2.0]]), (1, 2, 2))
        >>> lo.tolist(), hi[0, 0].tolist()
        ([[[1.0, 1.0], [1.0, 1.0]]], [3.0, 3.0])
    """
    if not isinstance(hypotheses, torch.Tensor) or hypotheses.ndim not in (2, 4):
        found = tuple(hypotheses.shape) if isinstance(hypotheses, torch.Tensor) else type(hypotheses).__name__
        raise ValueError(f"`hypotheses` must be (B, D, H, W) or (B, D), got {found}")
    lo, hi = hypotheses.amin(dim=1), hypotheses.amax(dim=1)
    if hypotheses.ndim == 2:
        lo, hi = lo.view(-1, 1, 1), hi.view(-1, 1, 1)
    try:
        return lo.expand(shape), hi.expand(shape)
    except RuntimeError:
        raise ValueError(
            f"`hypotheses` {tuple(hypotheses.shape)} do not match the ground truth {tuple(shape)}"
        ) from None


def stage_range_stats(
    outputs: Any, depth_gt_ms: Mapping[str, torch.Tensor], mask_ms: Mapping[str, torch.Tensor]
) -> dict[str, RangeStats]:
    """Coverage and mean length of every stage's searched depth range.

    Args:
        outputs: a :class:`~mvsblocks.models.outputs.DDRNetOutput` (or the CasMVSNet dict of stage dicts,
            each with ``"depth_values"`` / ``"hypotheses"``).
        depth_gt_ms: ``{"stage1": (B, H1, W1), ...}`` ground truth at each stage's resolution.
        mask_ms: the masks, same keys and shapes.

    Returns:
        ``{"stage1": RangeStats, ...}`` for every stage of ``outputs``, coarse to fine.

    Raises:
        KeyError: a stage of ``outputs`` has no ground truth or mask.
        ValueError: the shapes disagree.

    Example:
        >>> from mvsblocks.models.outputs import DDRNetOutput, StageOutput
        >>> hyp = torch.tensor([1.0, 2.0]).view(1, 2, 1, 1).expand(1, 2, 1, 2)
        >>> t = torch.zeros(1, 1, 2)
        >>> out = DDRNetOutput((StageOutput(t, t, hyp, hyp),))
        >>> stats = stage_range_stats(out, {"stage1": torch.tensor([[[1.5, 3.0]]])}, {"stage1": torch.ones(1, 1, 2)})
        >>> stats["stage1"].coverage, stats["stage1"].mean_length
        (0.5, 1.0)
    """
    stats = {}
    for key in _stage_keys(outputs):
        if key not in depth_gt_ms or key not in mask_ms:
            raise KeyError(f"`depth_gt_ms` and `mask_ms` need an entry {key!r} (the stages of `outputs`)")
        gt, stage = depth_gt_ms[key], outputs[key]
        hypotheses = stage["hypotheses"] if "hypotheses" in stage else stage["depth_values"]
        lo, hi = hypothesis_bounds(hypotheses, tuple(gt.shape))
        stats[key] = range_stats(lo, hi, gt, mask_ms[key])
    return stats


def _stage_keys(outputs: Any) -> list[str]:
    keys = [key for key in outputs if key.startswith("stage") and key[5:].isdigit()]
    if not keys:
        raise ValueError("`outputs` has no 'stage1', 'stage2', ... entries")
    return sorted(keys, key=lambda key: int(key[5:]))
