"""The numbers of the report: depth errors, per-stage depth ranges and fused-cloud metrics, JSON-ready.

Every value that :func:`json_ready` returns is a plain ``dict`` / ``list`` / ``int`` / ``float`` /
``str`` / ``None``; a non-finite float (an infinite MAE when a prediction is NaN, see
:mod:`mvsblocks.metrics.depth`) becomes ``None``, so ``metrics.json`` is strict JSON.

Example:
    >>> import torch
    >>> gt = torch.full((4, 4), 10.0)
    >>> row = depth_row(gt + 0.5, gt, torch.ones(4, 4, dtype=torch.bool), (1.0, 2.0))
    >>> row["mae"], row["within"]
    (0.5, [1.0, 1.0])
    >>> json_ready({"a": float("inf"), "b": (1, 2.5)})
    {'a': None, 'b': [1, 2.5]}
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple, Optional

import torch

from mvsblocks.metrics import depth_errors, range_stats

__all__ = ["StageMaps", "cloud_row", "depth_row", "json_ready", "range_row", "stage_maps"]


class StageMaps(NamedTuple):
    """One network stage on the reference view, every map ``(H_k, W_k)`` at the stage's resolution.

    Attributes:
        depth: the stage's depth.
        lo: the lowest depth hypothesis the stage searched at each pixel.
        hi: the highest one (``hi - lo`` is the stage's range length).
        target: the exact ground-truth depth at the stage's resolution.
        mask: where the ground truth is valid (bool).
        uncertainty: the REM output ``C`` of the stage, or ``None`` (the last stage has none).
    """

    depth: torch.Tensor
    lo: torch.Tensor
    hi: torch.Tensor
    target: torch.Tensor
    mask: torch.Tensor
    uncertainty: Optional[torch.Tensor] = None


def stage_maps(stages: Sequence[Any], targets: Sequence[torch.Tensor], masks: Sequence[torch.Tensor]) -> list:
    """:class:`StageMaps` of batch item 0 from the stage outputs of a DDRNet forward.

    Args:
        stages: the model's per-stage outputs (``DDRNetOutput.stages``), each with ``depth (B, H_k, W_k)``,
            ``hypotheses (B, D_k, H_k, W_k)`` and an optional ``uncertainty (B, H_k, W_k)``.
        targets: ground-truth depth ``(H_k, W_k)`` of each stage.
        masks: ground-truth validity ``(H_k, W_k)`` of each stage.

    Returns:
        One :class:`StageMaps` per stage, on the CPU in float32.
    """
    if not len(stages) == len(targets) == len(masks):
        raise ValueError(f"got {len(stages)} stages, {len(targets)} `targets` and {len(masks)} `masks`")
    maps = []
    for stage, target, mask in zip(stages, targets, masks):
        hypotheses = stage.hypotheses[0].detach().float().cpu()
        uncertainty = stage.uncertainty
        maps.append(
            StageMaps(
                depth=stage.depth[0].detach().float().cpu(),
                lo=hypotheses.amin(0),
                hi=hypotheses.amax(0),
                target=target.float().cpu(),
                mask=mask.bool().cpu(),
                uncertainty=None if uncertainty is None else uncertainty[0].detach().float().cpu(),
            )
        )
    return maps


def depth_row(
    depth: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, thresholds: Sequence[float]
) -> dict[str, Any]:
    """The errors of one depth map (see :func:`mvsblocks.metrics.depth_errors`) as a JSON-ready dict."""
    e = depth_errors(depth, target, mask, thresholds=thresholds)
    return json_ready(
        {
            "mae": e.mae,
            "rmse": e.rmse,
            "median": e.median,
            "thresholds": e.thresholds,
            "within": e.within,
            "count": e.count,
            "nonfinite": e.nonfinite,
        }
    )


def range_row(maps: StageMaps) -> dict[str, Any]:
    """Coverage and length of one stage's ranges (see :func:`mvsblocks.metrics.range_stats`), JSON-ready."""
    stats = range_stats(maps.lo, maps.hi, maps.target, maps.mask)
    valid = maps.mask & torch.isfinite(maps.target) & (maps.target > 0)
    length = (maps.hi - maps.lo)[valid].double()
    median = float(length.median()) if length.numel() else 0.0
    return json_ready(
        {
            "coverage": stats.coverage,
            "mean_length": stats.mean_length,
            "median_length": median,
            "count": stats.count,
            "resolution": list(maps.depth.shape),
        }
    )


def cloud_row(points: torch.Tensor, truth: torch.Tensor, *, tau: float, density: float, max_distance: float) -> dict:
    """Accuracy, completeness, overall (DTU protocol) and precision / recall / F-score of a fused cloud.

    Args:
        points: the fused points ``(N, 3)``.
        truth: the ground-truth surface points ``(M, 3)``.
        tau: the F-score's distance threshold (scene units).
        density: the DTU down-sampling distance (scene units).
        max_distance: the DTU outlier cap (scene units).

    Returns:
        A JSON-ready dict; the distances are ``None`` when the cloud is empty.
    """
    from mvsblocks.metrics import dtu_metrics, fscore  # the point-cloud metrics

    row: dict[str, Any] = {"points": int(points.shape[0]), "truth_points": int(truth.shape[0]), "tau": tau}
    row.update(density=density, max_distance=max_distance)
    if points.shape[0] == 0:
        return json_ready({**row, "accuracy": None, "completeness": None, "overall": None, "fscore": 0.0})
    dtu = dtu_metrics(points, truth, density=density, max_distance=max_distance)
    f = fscore(points, truth, tau)
    row.update(accuracy=dtu.accuracy, completeness=dtu.completeness, overall=dtu.overall)
    row.update(precision=f.precision, recall=f.recall, fscore=f.fscore)
    return json_ready(row)


def json_ready(value: Any) -> Any:
    """``value`` with tuples as lists, tensors and numpy scalars as numbers, non-finite floats as ``None``."""
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, torch.Tensor) and value.numel() == 1:
        value = value.item()
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):  # numpy scalars
        value = value.item()
    if isinstance(value, bool) or value is None or isinstance(value, (int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    raise TypeError(f"cannot write {type(value).__name__} to the report's JSON: {value!r}")
