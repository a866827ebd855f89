"""Point-cloud metrics: the DTU accuracy / completeness protocol and the Tanks-and-Temples F-score.

Written from the published descriptions (Aanæs et al., "Large-Scale Data for Multiple-View Stereopsis",
IJCV 2016; Knapitsch et al., "Tanks and Temples", SIGGRAPH 2017), not from the official scripts.

DTU (:func:`dtu_metrics`), in mm:

1. the prediction is thinned to ``density`` with :func:`downsample_points` (greedy: kept points are at
   least ``density`` apart, and every dropped point lies within ``density`` of a kept one);
2. **accuracy** is the mean distance from the thinned prediction points inside the observation mask
   (all of them without a mask) to the GT; **completeness** is the mean distance from the GT points
   above the ground plane (all without a plane) to the thinned prediction;
3. each mean leaves out the distances above ``max_distance`` (20 mm in the protocol); **overall** is
   the average of the two.

F-score (:func:`fscore`): precision is the share of prediction points closer than ``tau`` to the GT,
recall the share of GT points closer than ``tau`` to the prediction, ``F = 2PR / (P + R)`` (0 when both
are 0).

Conventions: a non-finite prediction point is an error: it is never within ``tau``, and in the DTU
accuracy it is an outlier (beyond any cap; with an observation mask it lies in no voxel and is left
out). GT points with a non-finite coordinate are dropped. **Undefined is not perfect**: a mean or a
share over no point is NaN (an empty prediction has no accuracy and no precision, an empty GT no
completeness and no recall; ``num_* = 0`` says why), never 0. A mean whose every distance was capped is
``+inf`` (every point is an error); distances to an empty set are ``+inf``, so an empty prediction has
an infinite completeness. ``overall`` is NaN when either half is. F is 0 when precision or recall is 0
(whatever the other is), NaN when one is undefined and the other is not 0. All distances are float64
(:func:`~mvsblocks.metrics.nearest.nearest_distances`).

Units: every distance (``density``, ``max_distance``, ``tau``, the results) is in the points' own
units, the scene units: mm on DTU (where the defaults 0.2 / 20 come from), metres for a COLMAP model
in metres (where 0.2 m thinning keeps almost nothing: pass e.g. ``density=0.002``).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Optional

import numpy as np
import torch

from mvsblocks.metrics.dtu_files import ObservationMask, points_above_plane, points_in_observation_mask
from mvsblocks.metrics.nearest import as_points, nearest_distances, require_scipy

__all__ = ["DTUResult", "FScoreResult", "downsample_points", "dtu_metrics", "fscore"]

#: the most candidate points counted per KD-tree query in :func:`downsample_points`
_BLOCK = 65536
#: the most (candidate, neighbour) pairs one ball query of :func:`downsample_points` returns, unless a
#: single kept point has more neighbours (its own list, at most N, is then fetched alone)
_PAIRS = 2**20
#: the smallest group of candidates queried without counting their neighbours first
_MIN_GROUP = 256


class DTUResult(NamedTuple):
    """DTU accuracy, completeness and overall, in the points' units (mm on DTU).

    Attributes:
        accuracy: mean prediction-to-GT distance of the evaluated prediction points, capped ones left out
            (NaN when no prediction point is evaluated: undefined, not perfect).
        completeness: mean GT-to-prediction distance of the evaluated GT points, capped ones left out
            (NaN when there is no GT point).
        overall: ``(accuracy + completeness) / 2`` (NaN when either is).
        num_pred: evaluated prediction points (after thinning and the observation mask).
        num_gt: evaluated GT points (finite, above the ground plane).
        pred_inliers: how many of the ``num_pred`` distances are ``<= max_distance`` (enter the mean).
        gt_inliers: how many of the ``num_gt`` distances are ``<= max_distance``.
        nonfinite: prediction points with a non-finite coordinate (never thinned away).
    """

    accuracy: float
    completeness: float
    overall: float
    num_pred: int
    num_gt: int
    pred_inliers: int
    gt_inliers: int
    nonfinite: int = 0


class FScoreResult(NamedTuple):
    """Precision, recall and F-score at ``tau``.

    Attributes:
        precision: share of prediction points closer than ``tau`` to the GT (NaN without prediction).
        recall: share of GT points closer than ``tau`` to the prediction (NaN without GT).
        fscore: ``2 P R / (P + R)``; 0 when P or R is 0, NaN when one is NaN and the other is not 0.
        tau: the distance threshold.
        num_pred: prediction points (non-finite ones included).
        num_gt: finite GT points.
    """

    precision: float
    recall: float
    fscore: float
    tau: float
    num_pred: int = 0
    num_gt: int = 0


def _check_distance(value: Any, name: str, *, positive: bool) -> float:
    number = float(value)
    if not math.isfinite(number) or number < 0 or (positive and number == 0):
        raise ValueError(f"`{name}` must be a finite number {'> 0' if positive else '>= 0'}, got {value}")
    return number


def _groups(counts: np.ndarray, budget: int) -> list[slice]:
    """Consecutive slices of ``counts`` whose sums stay ``<= budget`` (a single larger count goes alone).

    The k-th slice also holds at most ``2**k`` entries: in a dense cluster the first kept points drop
    the rest, so the groups after them are empty and their neighbour lists are never fetched.
    """
    groups, start, total = [], 0, 0
    for index, count in enumerate(counts.tolist()):
        if index > start and (total + count > budget or index - start >= 2 ** len(groups)):
            groups.append(slice(start, index))
            start, total = index, 0
        total += count
    groups.append(slice(start, len(counts)))
    return groups


def _most_per_cell(points: np.ndarray, density: float) -> int:
    """The most points in one cubic cell of side ``density`` (``N`` when the cell indices would overflow).

    A point's neighbours closer than ``density`` lie in the 27 cells around its own, so no point has
    more than ``27 ×`` this many: a bound on the pairs of a ball query that costs one sort.
    """
    low = np.floor(points.min(axis=0) / density)
    extent = np.floor(points.max(axis=0) / density) - low + 1
    if not np.isfinite(extent).all() or float(np.prod(extent)) >= 2.0**53:
        return points.shape[0]
    keys = np.zeros(points.shape[0])  # exact integers in float64 (below 2**53)
    for axis in range(3):
        keys *= extent[axis]
        keys += np.floor(points[:, axis] / density) - low[axis]
    return int(np.unique(keys, return_counts=True)[1].max())


def _thin(tree: Any, points: np.ndarray, survivors: np.ndarray, radius: float, state: tuple) -> None:
    """Keep each survivor in order unless removed, and remove its neighbours (one ball query)."""
    keep, removed = state
    neighbours = tree.query_ball_point(points[survivors], r=radius, workers=-1, return_sorted=False)
    for index, near in zip(survivors.tolist(), neighbours):
        if not removed[index]:
            keep[index] = True
            removed[near] = True


def _greedy_keep(points: np.ndarray, density: float) -> np.ndarray:
    """Bool mask of a greedy thinning in input order: keep a point, drop every point closer than density.

    Memory grows with ``N``, not with the pairs closer than ``density`` (``N²`` in a dense cluster): one
    ball query never returns more than about :data:`_PAIRS` pairs (unless one point alone has more
    neighbours; its list is at most ``N``), and only the surviving candidates are queried. When the
    cell bound (:func:`_most_per_cell`) allows groups of :data:`_MIN_GROUP` points or more, candidates
    go in groups of that size; otherwise (a dense cluster) the candidates of chunks of 1, 2, 4, ... up to
    :data:`_BLOCK` points have their neighbours counted first (no lists) and are grouped by the counts.
    """
    tree = require_scipy().cKDTree(points)
    radius = float(np.nextafter(density, 0.0))  # neighbours at exactly `density` are far enough
    n = points.shape[0]
    state = keep, removed = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    step = _PAIRS // (27 * _most_per_cell(points, density))
    if step >= _MIN_GROUP:
        for start in range(0, n, step):
            survivors = start + np.flatnonzero(~removed[start : start + step])
            if survivors.size:
                _thin(tree, points, survivors, radius, state)
        return keep
    start, size = 0, 1
    while start < n:  # chunks of 1, 2, 4, ... points up to _BLOCK: a cluster's first points drop the rest uncounted
        stop = min(n, start + size)
        candidates = start + np.flatnonzero(~removed[start:stop])
        if candidates.size:
            counts = tree.query_ball_point(points[candidates], r=radius, workers=-1, return_length=True)
            for group in _groups(np.asarray(counts), _PAIRS):
                survivors = candidates[group][~removed[candidates[group]]]
                if survivors.size:
                    _thin(tree, points, survivors, radius, state)
        start, size = stop, min(2 * size, _BLOCK)
    return keep


def downsample_points(points: Any, density: float) -> torch.Tensor:
    """Thin ``points`` so that the kept ones are at least ``density`` apart (greedy, in input order).

    Each point, in order, is kept unless an earlier kept point is closer than ``density``; so every
    dropped point lies within ``density`` of a kept one. This is the exact greedy rule (no voxel-grid
    approximation); it needs scipy (a KD-tree ball query per block of points). Points with a
    non-finite coordinate are left out.

    Args:
        points: ``(N, 3)`` tensor or array.
        density: the minimum spacing, ``>= 0`` (0 keeps every finite point).

    Returns:
        ``(K, 3)`` the kept points, in input order, with ``points``' dtype and device (float64 for an array).

    Example:
        >>> downsample_points(torch.tensor([[0.0, 0, 0], [0.1, 0, 0], [0.3, 0, 0], [0.45, 0, 0]]), 0.2)
        tensor([[0.0000, 0.0000, 0.0000],
                [0.3000, 0.0000, 0.0000]])
    """
    density = _check_distance(density, "density", positive=False)
    original = points if isinstance(points, torch.Tensor) else None
    values = as_points(points, "points")
    finite = torch.isfinite(values).all(dim=1)
    kept = finite.clone()
    if density > 0 and bool(finite.any()):
        kept[finite] = torch.from_numpy(_greedy_keep(values[finite].cpu().numpy(), density)).to(kept.device)
    return (original if original is not None else values)[kept]


def _capped_mean(distances: torch.Tensor, cap: float) -> tuple[float, int]:
    """(mean of the distances ``<= cap``, their count); NaN for no distance, ``+inf`` if all are capped."""
    inliers = distances[distances <= cap]
    if distances.numel() == 0:
        return math.nan, 0
    if inliers.numel() == 0:
        return math.inf, 0
    return float(inliers.mean()), int(inliers.numel())


def dtu_metrics(
    pred: Any,
    gt: Any,
    *,
    density: float = 0.2,
    max_distance: float = 20.0,
    observation_mask: Optional[ObservationMask] = None,
    ground_plane: Optional[Any] = None,
    backend: str = "auto",
) -> DTUResult:
    """DTU accuracy, completeness and overall of a predicted cloud (see the module's protocol).

    Args:
        pred: ``(N, 3)`` predicted points.
        gt: ``(M, 3)`` ground-truth points (the DTU STL clouds are already at 0.2 mm; they are not thinned).
        density: thinning distance of the prediction, ``>= 0`` (0: no thinning).
        max_distance: distances above it are left out of each mean, ``> 0``.
        observation_mask: an :class:`~mvsblocks.metrics.dtu_files.ObservationMask`; only prediction
            points in observed voxels enter the accuracy.
        ground_plane: ``(4,)`` plane ``(a, b, c, d)``; only GT points above it enter the completeness.
        backend: the nearest-neighbour backend (:func:`~mvsblocks.metrics.nearest.nearest_distances`).

    Returns:
        :class:`DTUResult`.

    Example:
        >>> gt = torch.tensor([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
        >>> dtu_metrics(gt + torch.tensor([0, 0, 0.5]), gt, density=0.0)[:3]
        (0.5, 0.5, 0.5)
        >>> dtu_metrics(torch.zeros(0, 3), gt).accuracy  # no prediction: undefined, not perfect
        nan
    """
    density = _check_distance(density, "density", positive=False)
    max_distance = _check_distance(max_distance, "max_distance", positive=True)
    pred, gt = as_points(pred, "pred"), as_points(gt, "gt")
    gt = gt[torch.isfinite(gt).all(dim=1)]
    finite = torch.isfinite(pred).all(dim=1)
    thinned = downsample_points(pred[finite], density)
    evaluated = torch.cat([thinned, pred[~finite]])
    if observation_mask is not None:
        evaluated = evaluated[points_in_observation_mask(evaluated, observation_mask).to(evaluated.device)]
    gt_evaluated = gt if ground_plane is None else gt[points_above_plane(gt, ground_plane)]
    accuracy, pred_inliers = _capped_mean(nearest_distances(evaluated, gt, backend), max_distance)
    completeness, gt_inliers = _capped_mean(nearest_distances(gt_evaluated, thinned, backend), max_distance)
    return DTUResult(
        accuracy=accuracy,
        completeness=completeness,
        overall=(accuracy + completeness) / 2,
        num_pred=int(evaluated.shape[0]),
        num_gt=int(gt_evaluated.shape[0]),
        pred_inliers=pred_inliers,
        gt_inliers=gt_inliers,
        nonfinite=int((~finite).sum()),
    )


def fscore(pred: Any, gt: Any, tau: float, *, backend: str = "auto") -> FScoreResult:
    """Tanks-and-Temples precision, recall and F-score at distance ``tau``.

    Args:
        pred: ``(N, 3)`` predicted points.
        gt: ``(M, 3)`` ground-truth points (non-finite ones are dropped).
        tau: the distance threshold, ``> 0`` (a distance counts when ``< tau``).
        backend: the nearest-neighbour backend.

    Returns:
        :class:`FScoreResult`: a share over an empty set is NaN (see the module's conventions).

    Example:
        >>> gt = torch.tensor([[0.0, 0, 0], [1.0, 0, 0]])
        >>> fscore(gt[:1], gt, tau=0.5)[:3]
        (1.0, 0.5, 0.6666666666666666)
    """
    tau = _check_distance(tau, "tau", positive=True)
    pred, gt = as_points(pred, "pred"), as_points(gt, "gt")
    gt = gt[torch.isfinite(gt).all(dim=1)]
    precision = _share_within(nearest_distances(pred, gt, backend), tau)
    recall = _share_within(nearest_distances(gt, pred, backend), tau)
    return FScoreResult(precision, recall, _harmonic_mean(precision, recall), tau, int(pred.shape[0]), int(gt.shape[0]))


def _harmonic_mean(precision: float, recall: float) -> float:
    """``2 P R / (P + R)``: 0 when either is 0 (even if the other is undefined), else NaN if either is."""
    if precision == 0 or recall == 0:
        return 0.0
    return 2 * precision * recall / (precision + recall)  # NaN propagates


def _share_within(distances: torch.Tensor, tau: float) -> float:
    """Share of ``distances < tau``; NaN for no distance (undefined, not 0 or 1)."""
    return int((distances < tau).sum()) / distances.numel() if distances.numel() else math.nan
