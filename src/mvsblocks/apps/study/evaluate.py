"""Score one trained model on the study's scenes: ranges, depth, and the fused cloud.

Per run, over the valid pixels of every scene's reference view (pooled, not averaged per scene):

- for stages 2 and 3, the range each pixel searched (``[min_D, max_D]`` of the stage's hypotheses,
  :func:`~mvsblocks.metrics.hypothesis_bounds`): mean length in scene units and in initial plane
  intervals ``Δ0 = (depth_values[-1] - depth_values[0]) / D0``, and coverage (``lo <= gt <= hi``);
  the lengths' histogram in ``Δ0`` (:data:`LENGTH_BINS`) and the coverage-versus-length curve
  (:func:`~mvsblocks.apps.study.aggregate.coverage_curve`);
- the final depth's MAE (scene units), relative MAE and share within τ, τ being one pixel of
  reprojection in the best source view (:func:`~mvsblocks.metrics.reprojection_tolerance`);
- synthetic scenes only: every view in turn is the reference, the ``V`` depth maps are fused
  (:func:`~mvsblocks.fusion.fuse_depth_maps`: photometric confidence above ``fusion_conf``, consistent in
  ``min(V - 1, 2)`` source views) and the cloud scored against the exact surface points with the DTU
  protocol (:func:`~mvsblocks.metrics.dtu_metrics`, no thinning, distances above ``max_distance`` left out);
  an empty cloud has no accuracy (``None``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Optional, Union

import torch

from mvsblocks.apps.estimators import DepthEstimator, NetworkEstimator
from mvsblocks.apps.study.aggregate import coverage_curve, length_histogram
from mvsblocks.apps.study.scenes import EvalScene, batch_cameras, scene_inputs
from mvsblocks.fusion import FusionConfig, FusionView, fuse_depth_maps
from mvsblocks.geometry import Cameras
from mvsblocks.metrics import dtu_metrics, hypothesis_bounds, reprojection_tolerance, tolerance_errors
from mvsblocks.models import DDRNet

__all__ = ["FUSION_CONF", "RANGE_STAGES", "evaluate_model"]

#: the stages whose searched range is reported (those whose range a sampler chose)
RANGE_STAGES = ("stage2", "stage3")
#: photometric confidence a fused pixel must exceed
FUSION_CONF = 0.5


class _Pixels:
    """Per-pixel ``lo, hi, gt, Δ0`` of the valid pixels of every scene, per range stage."""

    def __init__(self) -> None:
        self.parts: dict[str, list[torch.Tensor]] = {stage: [] for stage in RANGE_STAGES}

    def add(self, outputs: Any, batch: dict[str, Any]) -> None:
        planes = batch["depth_values"][0].double()
        delta0 = float(planes[-1] - planes[0]) / planes.numel()
        for stage in RANGE_STAGES:
            gt, mask = batch["depth"][stage][0].double(), batch["mask"][stage][0].bool()
            lo, hi = hypothesis_bounds(outputs[stage]["hypotheses"][:1].double().cpu(), (1, *gt.shape))
            valid = mask & (gt > 0)
            rows = torch.stack([lo[0][valid], hi[0][valid], gt[valid], torch.full_like(gt[valid], delta0)], 1)
            self.parts[stage].append(rows)

    def metrics(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for stage, parts in self.parts.items():
            lo, hi, gt, delta0 = torch.cat(parts).unbind(1) if parts else [torch.zeros(0)] * 4
            count = max(gt.numel(), 1)
            length = hi - lo
            out[f"{stage}_length"] = float(length.sum() / count)
            out[f"{stage}_length_d0"] = float((length / delta0.clamp_min(1e-30)).sum() / count)
            out[f"{stage}_coverage"] = float(((lo <= gt) & (gt <= hi)).sum() / count)
            out[f"{stage}_histogram"] = length_histogram(length / delta0.clamp_min(1e-30))
            out[f"{stage}_curve"] = coverage_curve(lo / delta0, hi / delta0, gt / delta0)
        return out


def _depth_sums(outputs: Any, scene: EvalScene) -> torch.Tensor:
    """``[n, Σ|e|, Σ|e|/gt, n within τ]`` of one scene's reference view."""
    K, E = batch_cameras(scene.batch)
    gt, mask = scene.batch["depth"]["stage3"][0], scene.batch["mask"]["stage3"][0].bool()
    tolerance = reprojection_tolerance(gt, K, E)
    depth = outputs["depth"][0].float().cpu()
    errors = tolerance_errors(depth, gt, mask, tolerance, (1.0,))
    n = float((mask & (gt > 0)).sum())
    if n == 0:  # no valid pixel: undefined metrics (NaN) add nothing to the sums
        return torch.zeros(4, dtype=torch.float64)
    return torch.tensor([n, errors.mae * n, errors.relative_mae * n, (1 - errors.bad[0]) * n], dtype=torch.float64)


def _fused_cloud(network: DepthEstimator, scene: EvalScene, first: Any) -> torch.Tensor:
    """The fused points of every view of a synthetic scene as the reference in turn (``first``: view 0's)."""
    sample = scene.sample
    num_views = sample.images.shape[0]
    views = []
    for ref in range(num_views):
        order = [ref] + [v for v in range(num_views) if v != ref]
        cameras = Cameras(sample.intrinsics[order][None], sample.extrinsics[order][None])
        outputs = first if ref == 0 else network(sample.images[order][None], cameras, sample.depth_values[None]).outputs
        views.append(
            FusionView(
                outputs["depth"][0].float().cpu(),
                outputs["photometric_confidence"][0].float().cpu(),
                sample.images[ref],
                sample.intrinsics[ref],
                sample.extrinsics[ref],
            )
        )
    pairs = [[v for v in range(num_views) if v != ref] for ref in range(num_views)]
    config = FusionConfig(conf_threshold=FUSION_CONF, min_views=min(num_views - 1, 2))
    return fuse_depth_maps(views, pairs, config).points


def _finite_or_none(value: float) -> Optional[float]:
    return value if math.isfinite(value) else None


def _cloud_metrics(points: list[torch.Tensor], gts: list[torch.Tensor], max_distance: float) -> dict[str, Any]:
    """Scene means of accuracy and completeness (``None`` when a scene has no cloud), and the points fused."""
    accuracy, completeness = 0.0, 0.0
    for pred, gt in zip(points, gts):
        result = dtu_metrics(pred, gt, density=0.0, max_distance=max_distance)
        accuracy += result.accuracy if pred.shape[0] else math.inf
        completeness += result.completeness
    fused = sum(int(pred.shape[0]) for pred in points)
    count = len(points)
    return {
        "accuracy": _finite_or_none(accuracy / count),
        "completeness": _finite_or_none(completeness / count),
        "fused_points": fused,
    }


def evaluate_model(
    model: Union[DDRNet, DepthEstimator], scenes: Sequence[EvalScene], device, max_distance: float
) -> dict[str, Any]:
    """Every metric of one run (see the module), JSON-ready; accuracy and completeness are scene means.

    ``model`` is a network (run as a :class:`~mvsblocks.apps.estimators.NetworkEstimator` on ``device``) or
    any estimator whose :attr:`~mvsblocks.apps.estimators.DepthEstimate.outputs` read like CasMVSNet's.
    """
    network = model if isinstance(model, DepthEstimator) else NetworkEstimator(model.to(device))
    pixels, sums, clouds, gts = _Pixels(), torch.zeros(4, dtype=torch.float64), [], []
    for scene in scenes:
        batch = scene.batch
        outputs = network(*scene_inputs(batch, device)).outputs
        pixels.add(outputs, batch)
        sums += _depth_sums(outputs, scene)
        if scene.sample is not None:
            clouds.append(_fused_cloud(network, scene, outputs))
            gts.append(scene.sample.points)
    n = max(float(sums[0]), 1.0)
    record = {"mae": float(sums[1]) / n, "relative_mae": float(sums[2]) / n, "within_tau": float(sums[3]) / n}
    record.update(pixels.metrics())
    if clouds:
        record.update(_cloud_metrics(clouds, gts, max_distance))
    return record
