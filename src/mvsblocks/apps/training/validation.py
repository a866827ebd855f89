"""Validation metrics of the trainer.

Over the ground-truth mask of every validation item:

- the final stage's depth MAE (scene units) and the share of pixels within 1, 2 and 4 depth intervals,
  the interval being the item's ``depth_values[1] - depth_values[0]``;
- for stages 1 and 2 (every stage that passes a range on), the coverage of the next range
  (``lo <= gt <= hi``, with the stage's own ``lo``/``hi`` against that stage's GT) and its mean length;
- the mean loss.

Statistics are pooled over pixels (not averaged per item). In a distributed run each rank evaluates its
shard and the sums are all-reduced, so every rank gets the numbers of the whole validation set.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import torch

from mvsblocks.apps.training.config import LOSS_UNITS
from mvsblocks.apps.training.distributed import DistContext, all_reduce_sum
from mvsblocks.geometry import Cameras
from mvsblocks.metrics import depth_errors, range_stats, tolerance_ms

__all__ = ["THRESHOLDS", "batch_loss", "move_batch", "validate"]

#: thresholds, in depth intervals, of the "within" metrics
THRESHOLDS = (1, 2, 4)


def move_batch(batch: Mapping[str, Any], device: torch.device) -> dict[str, Any]:
    """Tensors, dicts of tensors and :class:`Cameras` of a collated batch moved to ``device``; others as they are."""
    out: dict[str, Any] = {}
    for key, value in batch.items():
        if isinstance(value, (torch.Tensor, Cameras)):
            out[key] = value.to(device, non_blocking=True)
        elif isinstance(value, Mapping):
            out[key] = {k: v.to(device, non_blocking=True) for k, v in value.items()}
        else:
            out[key] = value
    return out


def check_ground_truth(batch: Mapping[str, Any]) -> None:
    """Raise ``ValueError`` when a batch carries no ground-truth depth (training and validation need it)."""
    if "depth" not in batch or "mask" not in batch:
        where = ""
        if "scan" in batch:
            where = f" (scans {list(batch['scan'])}, reference views {batch.get('ref_view')})"
        raise ValueError(f"a batch has no ground-truth `depth`/`mask`{where}; training needs depth maps")


def batch_loss(loss_fn: torch.nn.Module, out: Any, batch: Mapping[str, Any], loss_units: str = "depth") -> torch.Tensor:
    """``loss_fn``'s total on one batch, its depth errors in ``loss_units`` (``TrainConfig.loss_units``).

    ``"pixels"`` passes ``scale_ms=tolerance_ms(batch["depth"], batch["proj_matrices"])``, one pixel of
    reprojection at each stage's resolution; ``"percent"`` passes 1 % of the true depth.
    """
    if loss_units not in LOSS_UNITS:
        raise ValueError(f"`loss_units` must be one of {LOSS_UNITS}, got {loss_units!r}")
    if loss_units == "depth":
        loss, _ = loss_fn(out, batch["depth"], batch["mask"])
        return loss
    if loss_units == "pixels":
        scale_ms = tolerance_ms(batch["depth"], batch["proj_matrices"])
    else:
        scale_ms = {stage: 0.01 * depth for stage, depth in batch["depth"].items()}
    loss, _ = loss_fn(out, batch["depth"], batch["mask"], scale_ms=scale_ms)
    return loss


@torch.no_grad()
def validate(
    model: torch.nn.Module,
    loss_fn: torch.nn.Module,
    batches: Iterable[Mapping[str, Any]],
    ctx: DistContext,
    loss_units: str = "depth",
) -> dict[str, Any]:
    """Evaluate ``model`` (the unwrapped module, put in eval mode here and back after) over ``batches``.

    ``val_loss`` is :func:`batch_loss` in ``loss_units``.

    Returns:
        ``{"val_loss", "mae", "within_1", "within_2", "within_4", "count", "nonfinite", "finite_mae", "stage1_coverage",
        "stage1_range_length", "stage2_coverage", "stage2_range_length", ...}`` (the range entries for every
        stage that has a next range).
    """
    was_training = model.training
    model.eval()
    num_stages = len(model.config.num_hypotheses)
    sums = torch.zeros(_range_base(num_stages - 1) + 2, dtype=torch.float64)
    try:
        for batch in batches:
            check_ground_truth(batch)
            batch = move_batch(batch, ctx.device)
            out = model(batch["imgs"], batch["proj_matrices"], batch["depth_values"])
            loss = batch_loss(loss_fn, out, batch, loss_units)
            _accumulate(sums, float(loss), out, batch, num_stages)
    finally:
        model.train(was_training)
    return _metrics(all_reduce_sum(sums, ctx), num_stages)


def _range_base(k: int) -> int:
    """The index in the sums of range stage ``k``'s (covered, length, count); the length of the sums at N-1.

    The sums are: loss, items, |err|, count, one per threshold, then 3 per range stage, then the non-finite
    predictions and the |err| of the finite ones.
    """
    return 4 + len(THRESHOLDS) + 3 * k


def _accumulate(sums: torch.Tensor, loss: float, out: Any, batch: Mapping[str, Any], num_stages: int) -> None:
    """Add one batch's pooled statistics to ``sums``."""
    B = batch["imgs"].shape[0]
    sums[0] += loss * B
    sums[1] += B
    last = f"stage{num_stages}"
    for b in range(B):
        dv = batch["depth_values"][b]
        interval = float(dv[1] - dv[0])
        thresholds = [t * interval for t in THRESHOLDS]
        errors = depth_errors(out.depth[b], batch["depth"][last][b], batch["mask"][last][b], thresholds)
        if errors.count == 0:  # no valid pixel: its metrics are undefined (NaN) and it adds nothing
            continue
        sums[2] += errors.mae * errors.count
        sums[3] += errors.count
        for i, within in enumerate(errors.within):
            sums[4 + i] += round(within * errors.count)
        tail = _range_base(num_stages - 1)
        sums[tail] += errors.nonfinite
        if errors.count > errors.nonfinite:  # finite_mae is NaN when no prediction is finite
            sums[tail + 1] += errors.finite_mae * (errors.count - errors.nonfinite)
    for k in range(num_stages - 1):
        proposed = out.stages[k + 1]  # the range stage k proposed, carried by stage k + 1 at stage k's resolution
        if proposed.range_lo is None or proposed.range_hi is None:
            continue
        key = f"stage{k + 1}"
        stats = range_stats(proposed.range_lo, proposed.range_hi, batch["depth"][key], batch["mask"][key])
        if stats.count == 0:
            continue
        base = _range_base(k)
        sums[base] += round(stats.coverage * stats.count)
        sums[base + 1] += stats.mean_length * stats.count
        sums[base + 2] += stats.count


def _metrics(sums: torch.Tensor, num_stages: int) -> dict[str, Any]:
    """The metrics of the (all-reduced) sums."""
    count = float(sums[3])
    metrics: dict[str, Any] = {
        "val_loss": float(sums[0] / sums[1]) if sums[1] > 0 else None,
        "mae": float(sums[2]) / count if count else None,
    }
    for i, t in enumerate(THRESHOLDS):
        metrics[f"within_{t}"] = float(sums[4 + i]) / count if count else None
    metrics["count"] = int(count)
    tail = _range_base(num_stages - 1)
    nonfinite = float(sums[tail])
    metrics["nonfinite"] = int(nonfinite)  # non-finite predictions at valid pixels: they make `mae` inf
    metrics["finite_mae"] = float(sums[tail + 1]) / (count - nonfinite) if count > nonfinite else None
    for k in range(num_stages - 1):
        base = _range_base(k)
        range_count = float(sums[base + 2])
        metrics[f"stage{k + 1}_coverage"] = float(sums[base]) / range_count if range_count else None
        metrics[f"stage{k + 1}_range_length"] = float(sums[base + 1]) / range_count if range_count else None
    return metrics
