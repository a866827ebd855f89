"""Depth maps and clouds on disk scored as JSON-ready dicts: what ``mvsblocks evaluate`` writes.

- :func:`evaluate_depth_maps`: every predicted ``.pfm`` against the GT ``.pfm`` of the same name (and
  the mask ``.png`` when there is one) with :func:`~mvsblocks.metrics.depth.depth_errors`, per view and
  pooled over all the valid pixels, the GT brought to the prediction's grid by
  :func:`~mvsblocks.metrics.scan_truth.gt_on_prediction_grid`.
- :func:`evaluate_cloud`: a predicted PLY against a GT PLY or ``(M, 3)`` points with the DTU protocol
  (:func:`~mvsblocks.metrics.pointcloud.dtu_metrics`) and the F-score at ``tau``.

Every distance is in scene units (:data:`UNITS`). The results are plain floats, ints, lists and
strings (:func:`json_ready`): a number that is not finite is written as ``None`` and its key listed
under ``"nonfinite"`` of its section; when it is NaN (a metric over an empty set: undefined, e.g. the
accuracy of an empty prediction) the key is also listed under ``"undefined"``, while ``+inf`` is an
error (e.g. a non-finite predicted depth makes ``mae`` infinite). A metric's own ``nonfinite`` count
(non-finite predictions) is written as ``"nonfinite_count"``.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any, Optional, Union

import numpy as np
import torch

from mvsblocks.io import read_mask, read_pfm, read_ply
from mvsblocks.metrics.depth import depth_errors
from mvsblocks.metrics.dtu_files import ObservationMask, load_dtu_observation_mask, load_dtu_plane
from mvsblocks.metrics.pointcloud import dtu_metrics, fscore
from mvsblocks.metrics.scan_truth import cams_root, existing_folder, gt_on_prediction_grid

__all__ = ["RESAMPLING", "UNITS", "evaluate_cloud", "evaluate_depth_maps", "json_ready"]

logger = logging.getLogger(__name__)
PathLike = Union[str, Path]

#: what every distance of an evaluation is measured in
UNITS = "scene units, those of the cams (mm on DTU; metres for a COLMAP model in metres)"
#: how a GT of another grid reaches a prediction's (see :mod:`mvsblocks.metrics.scan_truth`)
RESAMPLING = "GT resampled to the prediction's grid through both cams (nearest GT pixel, same pose)"


def _ready_number(value: float) -> tuple[Optional[float], bool, bool]:
    """(the JSON value, is it non-finite, is it undefined (NaN))."""
    if math.isfinite(value):
        return value, False, False
    return None, True, math.isnan(value)


def json_ready(result: Any) -> dict[str, Any]:
    """A NamedTuple (or dict) as a dict of plain values; non-finite floats become ``None`` (see module).

    A field named ``nonfinite`` (the metrics' count of non-finite predictions) is written as
    ``nonfinite_count``, so that the ``nonfinite`` listing never hides it.

    Example:
        >>> json_ready({"mae": float("inf"), "within": (0.5, 1.0), "count": 2})
        {'mae': None, 'within': [0.5, 1.0], 'count': 2, 'nonfinite': ['mae']}
        >>> json_ready({"accuracy": float("nan"), "num_pred": 0})
        {'accuracy': None, 'num_pred': 0, 'nonfinite': ['accuracy'], 'undefined': ['accuracy']}
        >>> json_ready({"mae": float("inf"), "nonfinite": 3})
        {'mae': None, 'nonfinite_count': 3, 'nonfinite': ['mae']}
    """
    values = result._asdict() if hasattr(result, "_asdict") else dict(result)
    out: dict[str, Any] = {}
    nonfinite, undefined = [], []
    for key, value in values.items():
        flags = []
        if isinstance(value, (tuple, list)):
            ready = [_ready_number(float(v)) for v in value]
            value, flags = [r[0] for r in ready], [r[1:] for r in ready]
        elif isinstance(value, float):
            value, *flag = _ready_number(value)
            flags = [tuple(flag)]
        if any(bad for bad, _ in flags):
            nonfinite.append(key)
        if any(nan for _, nan in flags):
            undefined.append(key)
        out["nonfinite_count" if key == "nonfinite" else key] = value
    if nonfinite:
        out["nonfinite"] = nonfinite
    if undefined:
        out["undefined"] = undefined
    return out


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
            (its ``depths/``, with the cams of ``cams/`` at the depth maps' resolution).
        gt_dir: a folder of GT ``{view}.pfm`` maps, or a scan in the evaluation layout (its ``depths/``,
            with the masks of ``masks/`` and the cams of ``cams/``).
        mask_dir: a folder of ``{view}.png`` masks (default: the scan's ``masks/``, if any; without a
            mask every pixel with a finite GT > 0 counts).
        thresholds: the ``within`` thresholds, in scene units.

    The GT reaches the prediction's grid by one documented rule (see the module): when both folders
    have ``cams/{view}_cam.txt`` (of one pose), through :func:`~mvsblocks.metrics.resample_to_camera`
    (nearest GT pixel; outside the GT image or off its mask is invalid), so a downscaled and cropped
    reconstruction is scored against full-size GT; without cams, a GT of the same shape is used as is
    and one an integer factor larger is subsampled by that stride (pixel ``i`` on GT pixel ``i * s``).

    Returns:
        ``{"views": {name: errors}, "pooled": errors, "missing_gt": [names], "resampled": [names],
        "thresholds": [...], "units": str}`` where ``errors`` are the
        :class:`~mvsblocks.metrics.depth.DepthErrors` fields (:func:`json_ready`) and ``resampled``
        names the views whose GT was resampled through the cams.

    Raises:
        FileNotFoundError: a folder is missing, or ``pred_dir`` holds no ``.pfm``.
        ValueError: a prediction and its GT differ in shape and cannot be resampled (no cams), or their
            cams differ in pose.

    Example:
        >>> import tempfile
        >>> from mvsblocks.io import write_pfm
        >>> root = Path(tempfile.mkdtemp())
        >>> write_pfm(root / "pred" / "a.pfm", np.array([[1.0, 2.0]]))
        >>> write_pfm(root / "gt" / "a.pfm", np.array([[1.0, 3.0]]))
        >>> evaluate_depth_maps(root / "pred", root / "gt")["pooled"]["mae"]
        0.5
    """
    preds, gts = existing_folder(pred_dir, "depths", "pred_dir"), existing_folder(gt_dir, "depths", "gt_dir")
    roots = (cams_root(Path(pred_dir)), cams_root(Path(gt_dir)))
    masks = Path(mask_dir) if mask_dir is not None else Path(gt_dir) / "masks"
    files = sorted(preds.glob("*.pfm"))
    if not files:
        raise FileNotFoundError(f"no .pfm depth maps in {str(preds)!r}")
    views, missing, resampled, pooled = {}, [], [], ([], [], [])
    for file in files:
        if not (gts / file.name).is_file():
            missing.append(file.stem)
            continue
        pred, gt = read_pfm(file), read_pfm(gts / file.name)
        mask_file = masks / f"{file.stem}.png"
        mask = read_mask(mask_file) if mask_file.is_file() else np.ones_like(gt, bool)
        gt, mask, moved = gt_on_prediction_grid(file.stem, pred.shape, gt, mask, roots)
        if moved:
            resampled.append(file.stem)
        tensors = [torch.from_numpy(np.ascontiguousarray(a)) for a in (pred, gt, mask)]
        views[file.stem] = json_ready(depth_errors(*tensors, thresholds=thresholds))
        for store, tensor in zip(pooled, tensors):
            store.append(tensor.reshape(-1))
    if missing:
        logger.warning("%d predicted depth maps have no GT in %s: %s", len(missing), gts, missing[:5])
    if resampled:
        logger.info("%d views scored with the %s", len(resampled), RESAMPLING)
    if views:
        total = depth_errors(*(torch.cat(store) for store in pooled), thresholds=thresholds)
    else:
        total = depth_errors(torch.zeros(0), torch.zeros(0), torch.zeros(0), thresholds=thresholds)
    return {
        "views": views,
        "pooled": json_ready(total),
        "missing_gt": missing,
        "resampled": resampled,
        "thresholds": list(thresholds),
        "units": UNITS,
    }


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
        pred_ply: the predicted cloud: a PLY path (:func:`mvsblocks.io.read_ply`), a
            :class:`~mvsblocks.io.PointCloud` or ``(N, 3)`` points.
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
