"""Nearest-neighbour distances between point clouds: a KD-tree (scipy) or chunked brute force (torch).

:func:`nearest_distances` gives, for every query point, the Euclidean distance to the closest reference
point, in float64. Two backends:

- ``"kdtree"``: :class:`scipy.spatial.cKDTree` over the reference, queried on every core. scipy is an
  optional dependency (the ``cli`` and ``dev`` extras); it is imported only when used.
- ``"torch"``: brute force over query x reference chunks of at most :data:`CHUNK_PAIRS` pairs (so memory
  stays bounded whatever the sizes): one matrix product per chunk gives ``|r|^2 - 2 q.r``, a running
  argmin picks the neighbour, and its distance is recomputed exactly from the coordinate differences
  (so it matches a naive loop; only near-ties, equal to ~1e-12 mm, may pick the other neighbour).
  Runs on the inputs' device.

``"auto"`` takes the KD-tree when scipy is importable and torch otherwise. Measured with
``python benchmarks/nearest_neighbours.py --max-brute-pairs 20000000000`` (2 shared CPU cores, load 2.5-6
from other jobs, torch 2.13 CPU, scipy 1.17, uniform points in a 100 mm cube, medians of 3 runs), the
KD-tree is the faster by two to three orders of magnitude:

====================  =================  ====================================================
query x reference     kdtree             torch (chunked brute force)
====================  =================  ====================================================
1e5 x 1e5             0.67 s             84 s (126x the KD-tree)
1e6 x 1e6             2.0 s, 58 MiB      1180 s, 53 MiB (592x; 2e4 x 1e6 timed, x50 linearly)
====================  =================  ====================================================

The two agree to 1e-14 mm. The brute force's memory stays bounded by :data:`CHUNK_PAIRS`.

Conventions: a query point with a non-finite coordinate has distance ``+inf``; reference points with a
non-finite coordinate are ignored; an empty reference gives ``+inf`` everywhere; an empty query gives an
empty result.
"""

from __future__ import annotations

import importlib
import math
from typing import Any, Union

import numpy as np
import torch

__all__ = ["BACKENDS", "CHUNK_PAIRS", "as_points", "nearest_distances", "require_scipy"]

#: the accepted ``backend`` values
BACKENDS = ("auto", "kdtree", "torch")
#: the most query x reference pairs one brute-force chunk holds (2**20 float64 = 8 MiB)
CHUNK_PAIRS = 2**20

PointsLike = Union[torch.Tensor, np.ndarray]


def require_scipy(module: str = "scipy.spatial") -> Any:
    """Import ``module`` from scipy, or raise an :class:`ImportError` that says how to install it.

    Example:
        >>> require_scipy().cKDTree.__name__
        'cKDTree'
    """
    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise ImportError(f"{module} is needed here: `pip install scipy` (or `pip install mvsblocks[cli]`)") from error


def _scipy_available() -> bool:
    try:
        require_scipy()
    except ImportError:
        return False
    return True


def as_points(points: Any, name: str) -> torch.Tensor:
    """``points`` as an ``(N, 3)`` float64 tensor (on its own device), after checking the shape.

    Args:
        points: ``(N, 3)`` tensor, array or nested sequence of real numbers.
        name: the argument's name, for the error message.

    Raises:
        TypeError: not numeric.
        ValueError: not of shape ``(N, 3)``.

    Example:
        >>> as_points([[0, 1, 2]], "pred").dtype
        torch.float64
    """
    if not isinstance(points, torch.Tensor):
        try:
            points = torch.as_tensor(np.asarray(points, dtype=np.float64))
        except (TypeError, ValueError) as error:
            raise TypeError(f"`{name}` must be an (N, 3) array of numbers, got {type(points).__name__}") from error
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"`{name}` must have shape (N, 3), got {tuple(points.shape)}")
    if points.is_complex() or points.dtype == torch.bool:
        raise TypeError(f"`{name}` must hold real numbers, got {points.dtype}")
    return points.to(torch.float64)


def _kdtree(query: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
    spatial = require_scipy()
    tree = spatial.cKDTree(reference.cpu().numpy(), balanced_tree=False, compact_nodes=False)
    distances, _ = tree.query(query.cpu().numpy(), k=1, workers=-1)
    return torch.from_numpy(np.asarray(distances, dtype=np.float64)).to(query.device)


def _brute_force(query: torch.Tensor, reference: torch.Tensor, chunk_pairs: int) -> torch.Tensor:
    """Chunked ``argmin_j |r_j|^2 - 2 q.r_j`` (one matrix product per chunk), then the exact distance."""
    centre = reference.mean(dim=0)  # centring keeps the matrix-product scores accurate
    query, reference = query - centre, reference - centre
    squared_norms = reference.square().sum(dim=1)
    M = reference.shape[0]
    ref_step = min(M, max(1, math.isqrt(chunk_pairs)))
    query_step = max(1, chunk_pairs // ref_step)
    index = torch.empty(query.shape[0], dtype=torch.long, device=query.device)
    for start in range(0, query.shape[0], query_step):
        chunk = query[start : start + query_step]
        best = torch.full((chunk.shape[0],), math.inf, dtype=torch.float64, device=query.device)
        best_index = torch.zeros(chunk.shape[0], dtype=torch.long, device=query.device)
        for ref_start in range(0, M, ref_step):
            stop = ref_start + ref_step
            scores = torch.addmm(squared_norms[ref_start:stop], chunk, reference[ref_start:stop].T, alpha=-2)
            values, where = scores.min(dim=1)
            better = values < best
            best = torch.where(better, values, best)
            best_index = torch.where(better, where + ref_start, best_index)
        index[start : start + chunk.shape[0]] = best_index
    return (query - reference[index]).norm(dim=1)


def nearest_distances(
    query: PointsLike, reference: PointsLike, backend: str = "auto", *, chunk_pairs: int = CHUNK_PAIRS
) -> torch.Tensor:
    """Distance from every query point to its nearest reference point.

    Args:
        query: ``(N, 3)`` points (tensor or array).
        reference: ``(M, 3)`` points.
        backend: ``"auto"`` (KD-tree if scipy is installed, else torch), ``"kdtree"`` or ``"torch"``.
        chunk_pairs: the most query x reference pairs one torch chunk holds (memory bound of ``"torch"``).

    Returns:
        ``(N,)`` float64 distances, on ``query``'s device (CPU for an array); ``+inf`` for a non-finite
        query point or when no reference point is finite.

    Raises:
        ValueError: a shape other than ``(N, 3)``, an unknown ``backend``, ``chunk_pairs < 1``.
        ImportError: ``backend="kdtree"`` without scipy.

    Example:
        >>> ref = torch.tensor([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
        >>> nearest_distances(torch.tensor([[3.0, 4.0, 0.0], [10.0, 0.0, 1.0]]), ref).tolist()
        [5.0, 1.0]
        >>> nearest_distances(torch.tensor([[3.0, 4.0, 0.0]]), ref, backend="torch").tolist()
        [5.0]
    """
    if backend not in BACKENDS:
        raise ValueError(f"`backend` must be one of {BACKENDS}, got {backend!r}")
    if int(chunk_pairs) < 1:
        raise ValueError(f"`chunk_pairs` must be >= 1, got {chunk_pairs}")
    query_points, reference_points = as_points(query, "query"), as_points(reference, "reference")
    reference_points = reference_points[torch.isfinite(reference_points).all(dim=1)].to(query_points.device)
    out = torch.full((query_points.shape[0],), math.inf, dtype=torch.float64, device=query_points.device)
    finite = torch.isfinite(query_points).all(dim=1)
    if reference_points.shape[0] == 0 or not bool(finite.any()):
        return out
    if backend == "auto":
        backend = "kdtree" if _scipy_available() else "torch"
    if backend == "kdtree":
        out[finite] = _kdtree(query_points[finite], reference_points)
    else:
        out[finite] = _brute_force(query_points[finite], reference_points, int(chunk_pairs))
    return out
