"""Evaluate a reconstruction: depth maps against GT depth maps, and a fused cloud against a GT cloud.

- :func:`evaluate_depth_maps`: every predicted ``.pfm`` against the GT ``.pfm`` of the same name (and
  the mask ``.png`` when there is one) with :func:`~mvsblocks.metrics.depth.depth_errors`, per view and
  pooled over all the valid pixels.
- :func:`evaluate_cloud`: a predicted PLY against a GT PLY or ``(M, 3)`` points with the DTU protocol
  (:func:`~mvsblocks.metrics.pointcloud.dtu_metrics`) and the F-score at ``tau``.
- :class:`EvaluateConfig` and :func:`run_evaluation`: what ``mvsblocks evaluate`` calls.

The results are JSON-ready dicts: plain floats, ints, lists and strings; a non-finite number (an
infinite error, see the metrics' conventions) is written as ``None`` and its key listed under
``"nonfinite"`` of its section.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional, Union

import numpy as np
import torch

from mvsblocks.data.io import atomic_file, read_mask, read_pfm
from mvsblocks.fusion import read_ply
from mvsblocks.metrics import (
    ObservationMask,
    depth_errors,
    dtu_metrics,
    fscore,
    load_dtu_observation_mask,
    load_dtu_plane,
)
from mvsblocks.settings import documented, setting

__all__ = ["EvaluateConfig", "evaluate_cloud", "evaluate_depth_maps", "json_ready", "run_evaluation"]

logger = logging.getLogger(__name__)
PathLike = Union[str, Path]


def json_ready(result: Any) -> dict[str, Any]:
    """A NamedTuple (or dict) as a dict of plain values; non-finite floats become ``None`` (see module).

    Example:
        >>> json_ready({"mae": float("inf"), "within": (0.5, 1.0), "count": 2})
        {'mae': None, 'within': [0.5, 1.0], 'count': 2, 'nonfinite': ['mae']}
    """
    values = result._asdict() if hasattr(result, "_asdict") else dict(result)
    out: dict[str, Any] = {}
    bad = []
    for key, value in values.items():
        if isinstance(value, (tuple, list)):
            value = [float(v) for v in value]
        if isinstance(value, float) and not math.isfinite(value):
            bad.append(key)
            value = None
        out[key] = value
    if bad:
        out["nonfinite"] = bad
    return out


def _folder(path: PathLike, sub: str, what: str) -> Path:
    """``path/sub`` when that folder exists (a reconstruction or scan folder), else ``path`` itself."""
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"`{what}` must be a folder, got {str(path)!r}")
    return path / sub if (path / sub).is_dir() else path


def _match(gt: np.ndarray, shape: tuple[int, ...], name: str) -> np.ndarray:
    """GT at the prediction's ``shape``: as is, or subsampled by an integer stride (pixel i <-> i * s)."""
    if gt.shape == shape:
        return gt
    stride = gt.shape[0] // shape[0] if shape[0] else 0
    if stride > 1 and gt.shape == (shape[0] * stride, shape[1] * stride):
        return gt[::stride, ::stride]
    raise ValueError(f"{name}: prediction {shape} and GT {gt.shape} differ (and not by an integer factor)")


def evaluate_depth_maps(
    pred_dir: PathLike,
    gt_dir: PathLike,
    *,
    mask_dir: Optional[PathLike] = None,
    thresholds: tuple[float, ...] = (1.0, 2.0, 4.0),
) -> dict[str, Any]:
    """Depth errors of every predicted depth map that has a GT map of the same name.

    Args:
        pred_dir: a folder of ``{view}.pfm`` depth maps, or a ``mvsblocks reconstruct`` output folder
            (its ``depths/``).
        gt_dir: a folder of GT ``{view}.pfm`` maps, or a scan in the evaluation layout (its ``depths/``,
            with the masks of ``masks/``). A GT map an integer factor larger than the prediction is
            subsampled by that stride.
        mask_dir: a folder of ``{view}.png`` masks (default: the scan's ``masks/``, if any; without a
            mask every pixel with a finite GT > 0 counts).
        thresholds: the ``within`` thresholds, in scene units.

    Returns:
        ``{"views": {name: errors}, "pooled": errors, "missing_gt": [names], "thresholds": [...]}`` where
        ``errors`` are the :class:`~mvsblocks.metrics.depth.DepthErrors` fields (:func:`json_ready`).

    Raises:
        FileNotFoundError: a folder is missing, or ``pred_dir`` holds no ``.pfm``.
        ValueError: a prediction and its GT differ in shape.
    """
    preds, gts = _folder(pred_dir, "depths", "pred_dir"), _folder(gt_dir, "depths", "gt_dir")
    masks = Path(mask_dir) if mask_dir is not None else Path(gt_dir) / "masks"
    files = sorted(preds.glob("*.pfm"))
    if not files:
        raise FileNotFoundError(f"no .pfm depth maps in {str(preds)!r}")
    views, missing, pooled = {}, [], ([], [], [])
    for file in files:
        if not (gts / file.name).is_file():
            missing.append(file.stem)
            continue
        pred = read_pfm(file)
        gt = _match(read_pfm(gts / file.name), pred.shape, file.stem)
        mask_file = masks / f"{file.stem}.png"
        mask = _match(read_mask(mask_file), pred.shape, file.stem) if mask_file.is_file() else np.ones_like(gt, bool)
        tensors = [torch.from_numpy(np.ascontiguousarray(a)) for a in (pred, gt, mask)]
        views[file.stem] = json_ready(depth_errors(*tensors, thresholds=thresholds))
        for store, tensor in zip(pooled, tensors):
            store.append(tensor.reshape(-1))
    if missing:
        logger.warning("%d predicted depth maps have no GT in %s: %s", len(missing), gts, missing[:5])
    if views:
        total = depth_errors(*(torch.cat(store) for store in pooled), thresholds=thresholds)
    else:
        total = depth_errors(torch.zeros(0), torch.zeros(0), torch.zeros(0), thresholds=thresholds)
    return {"views": views, "pooled": json_ready(total), "missing_gt": missing, "thresholds": list(thresholds)}


def _points(source: Any, name: str) -> tuple[torch.Tensor, str]:
    """(points, a description) of a PLY path, a PointCloud or an (N, 3) array."""
    if isinstance(source, (str, Path)):
        return read_ply(source).points, str(source)
    if hasattr(source, "points"):
        return source.points, f"{type(source).__name__} in memory"
    if isinstance(source, (torch.Tensor, np.ndarray)):
        return torch.as_tensor(source), f"{tuple(source.shape)} array"
    raise TypeError(f"`{name}` must be a PLY path, a PointCloud or an (N, 3) array, got {type(source).__name__}")


def evaluate_cloud(
    pred_ply: Any,
    gt: Any,
    *,
    tau: float = 1.0,
    density: float = 0.2,
    max_distance: float = 20.0,
    observation_mask: Union[PathLike, ObservationMask, None] = None,
    ground_plane: Union[PathLike, Any, None] = None,
    backend: str = "auto",
) -> dict[str, Any]:
    """DTU accuracy / completeness / overall and the F-score of a predicted cloud.

    Args:
        pred_ply: the predicted cloud: a PLY path (:func:`mvsblocks.fusion.read_ply`), a
            :class:`~mvsblocks.fusion.PointCloud` or ``(N, 3)`` points.
        gt: the GT cloud, in the same forms.
        tau: the F-score threshold (scene units; mm on DTU).
        density: the DTU thinning distance of the prediction.
        max_distance: the DTU outlier cap.
        observation_mask: an ``ObsMask*.mat`` path or an :class:`~mvsblocks.metrics.ObservationMask`.
        ground_plane: a ``Plane*.mat`` path or the 4 numbers ``(a, b, c, d)``.
        backend: the nearest-neighbour backend.

    Returns:
        ``{"dtu": DTUResult fields, "fscore": FScoreResult fields, "pred": str, "gt": str, "settings": {...}}``.

    Example:
        >>> gt = torch.tensor([[0.0, 0, 0], [1.0, 0, 0]])
        >>> result = evaluate_cloud(gt, gt, tau=0.5, density=0.0)
        >>> result["dtu"]["overall"], result["fscore"]["fscore"]
        (0.0, 1.0)
    """
    pred_points, pred_name = _points(pred_ply, "pred_ply")
    gt_points, gt_name = _points(gt, "gt")
    if isinstance(observation_mask, (str, Path)):
        observation_mask = load_dtu_observation_mask(observation_mask)
    if isinstance(ground_plane, (str, Path)):
        ground_plane = load_dtu_plane(ground_plane)
    dtu = dtu_metrics(
        pred_points,
        gt_points,
        density=density,
        max_distance=max_distance,
        observation_mask=observation_mask,
        ground_plane=ground_plane,
        backend=backend,
    )
    scores = fscore(pred_points, gt_points, tau, backend=backend)
    settings = {"tau": float(tau), "density": float(density), "max_distance": float(max_distance)}
    settings.update(observation_mask=observation_mask is not None, ground_plane=ground_plane is not None)
    return {
        "dtu": json_ready(dtu),
        "fscore": json_ready(scores),
        "pred": pred_name,
        "gt": gt_name,
        "settings": settings,
    }


@documented
@dataclass(frozen=True)
class EvaluateConfig:
    """What ``mvsblocks evaluate RECONSTRUCTION`` compares, and how.

    Example:
        >>> EvaluateConfig().tau, EvaluateConfig().backend
        (1.0, 'auto')
    """

    gt_depths: Optional[str] = setting(None, "GT depth maps: a scan folder (depths/, masks/) or a folder of .pfm.")
    masks: Optional[str] = setting(None, "Folder of {view}.png masks (default: the scan's masks/).")
    gt_cloud: Optional[str] = setting(None, "GT point cloud (.ply) for the DTU and F-score metrics.")
    obs_mask: Optional[str] = setting(None, "DTU ObsMask*.mat: only observed prediction points count for accuracy.")
    plane: Optional[str] = setting(None, "DTU Plane*.mat: only GT points above it count for completeness.")
    thresholds: tuple[float, ...] = setting((1.0, 2.0, 4.0), "Depth-error thresholds (scene units).")
    tau: float = setting(1.0, "F-score distance threshold (scene units; mm on DTU).")
    density: float = setting(0.2, "DTU thinning: keep prediction points at least this far apart (0: all).")
    max_distance: float = setting(20.0, "DTU outlier cap: distances above it leave the means.")
    backend: str = setting("auto", "Nearest-neighbour search.", choices=("auto", "kdtree", "torch"))
    output: Optional[str] = setting(None, "Write the metrics JSON here (default: RECONSTRUCTION/metrics.json).")
    force: bool = setting(False, "Overwrite an existing metrics JSON.")


def run_evaluation(reconstruction: PathLike, config: EvaluateConfig = EvaluateConfig()) -> dict[str, Any]:
    """Evaluate a ``mvsblocks reconstruct`` folder (or a ``.ply``) and write the JSON; returns the dict.

    ``"depth"`` holds :func:`evaluate_depth_maps` (when ``gt_depths`` is set), ``"cloud"`` holds
    :func:`evaluate_cloud` of ``fused.ply`` (or the given ``.ply``) when ``gt_cloud`` is set.

    Raises:
        ValueError: neither ``gt_depths`` nor ``gt_cloud`` is set.
        FileExistsError: the JSON exists and ``force`` is not set.
    """
    if config.gt_depths is None and config.gt_cloud is None:
        raise ValueError("nothing to evaluate: set `gt_depths` and/or `gt_cloud`")
    root = Path(reconstruction)
    result: dict[str, Any] = {"reconstruction": str(root)}
    if config.gt_depths is not None:
        result["depth"] = evaluate_depth_maps(
            root, config.gt_depths, mask_dir=config.masks, thresholds=config.thresholds
        )
    if config.gt_cloud is not None:
        ply = root if root.suffix.lower() == ".ply" else root / "fused.ply"
        result["cloud"] = evaluate_cloud(
            ply,
            config.gt_cloud,
            tau=config.tau,
            density=config.density,
            max_distance=config.max_distance,
            observation_mask=config.obs_mask,
            ground_plane=config.plane,
            backend=config.backend,
        )
    output = Path(config.output) if config.output else (root.parent if root.suffix else root) / "metrics.json"
    with atomic_file(output, config.force) as staged:
        staged.write_text(json.dumps(result, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    result["output"] = str(output)
    return result
