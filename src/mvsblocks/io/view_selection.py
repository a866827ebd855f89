"""The two default view selections of a scene: by camera angle, and MVSNet's score from sparse points.

- :func:`camera_angle_pairs` needs only the cameras (what :func:`~mvsblocks.io.write_eval_layout`
  uses when no ``pairs`` are given);
- :func:`view_selection_scores` is MVSNet's pairwise score from shared sparse points (what
  :func:`~mvsblocks.io.import_colmap` uses).
"""

from __future__ import annotations

from typing import Any, List

import numpy as np

from mvsblocks.io._common import to_numpy
from mvsblocks.io.pair import ViewPair

__all__ = ["camera_angle_pairs", "view_selection_scores"]


def _camera_centres(extrinsics: np.ndarray) -> np.ndarray:
    """World-space camera centres ``(V, 3)`` of world→camera ``(V, 4, 4)``: ``C = -R^T t``."""
    rot = extrinsics[:, :3, :3]
    return -np.einsum("vji,vj->vi", rot, extrinsics[:, :3, 3])


def camera_angle_pairs(extrinsics: Any, scene_depth: Any) -> List[ViewPair]:
    """Default view selection: all other views, sorted by the angle between the camera centres.

    For reference ``r`` the angle is measured at the scene point ``X_r`` on ``r``'s optical axis at
    ``scene_depth[r]``: ``θ = ∠(C_r − X_r, C_s − X_r)``. Sources are sorted by increasing ``θ``
    (nearest viewpoint first) and scored ``cos θ``.

    Args:
        extrinsics: world→camera ``(V, 4, 4)``.
        scene_depth: ``(V,)`` (or a scalar) typical scene depth of each view, e.g. the middle of its range.

    Returns:
        One :class:`ViewPair` per view with the ``V − 1`` other views.

    Example:
        >>> E = np.stack([np.eye(4)] * 3); E[1, 0, 3] = -1.0; E[2, 0, 3] = -3.0
        >>> camera_angle_pairs(E, 10.0)[0].src_views
        [1, 2]
    """
    extrinsics = to_numpy(extrinsics).astype(np.float64)
    if extrinsics.ndim != 3 or extrinsics.shape[1:] != (4, 4):
        raise ValueError(f"`extrinsics` must have shape (V, 4, 4), got {extrinsics.shape}")
    num_views = extrinsics.shape[0]
    depth = np.broadcast_to(to_numpy(scene_depth).astype(np.float64), (num_views,))
    centres = _camera_centres(extrinsics)
    axes = extrinsics[:, 2, :3]  # the optical axis in world coordinates: the third row of R
    pairs = []
    for ref in range(num_views):
        point = centres[ref] + depth[ref] * axes[ref]
        rays = centres - point
        rays /= np.maximum(np.linalg.norm(rays, axis=1, keepdims=True), 1e-12)
        cosines = np.clip(rays @ rays[ref], -1.0, 1.0)
        order = [int(v) for v in np.argsort(-cosines, kind="stable") if v != ref]
        pairs.append(ViewPair(ref, [(v, float(cosines[v])) for v in order]))
    return pairs


def _gaussian_weight(theta: np.ndarray, theta0: float, sigma_low: float, sigma_high: float) -> np.ndarray:
    sigma = np.where(theta <= theta0, sigma_low, sigma_high)
    return np.exp(-((theta - theta0) ** 2) / (2.0 * sigma**2))


def view_selection_scores(
    centres: np.ndarray,
    points: np.ndarray,
    visibility: np.ndarray,
    theta0: float = 5.0,
    sigma_low: float = 1.0,
    sigma_high: float = 10.0,
    chunk: int = 4096,
) -> np.ndarray:
    """MVSNet's pairwise view-selection score from shared sparse points.

    ``score(i, j) = Σ_p G(θ_ij(p))`` over the points ``p`` seen by both views, where ``θ_ij(p)`` is the
    angle (degrees) between the rays from ``p`` to the two camera centres and
    ``G(θ) = exp(−(θ − θ0)² / (2σ²))`` with ``σ = sigma_low`` for ``θ ≤ θ0`` and ``sigma_high`` above.

    Args:
        centres: camera centres ``(V, 3)``.
        points: sparse points ``(P, 3)``.
        visibility: ``(V, P)`` bool, whether view ``v`` observes point ``p``.
        theta0, sigma_low, sigma_high: the Gaussian's peak and widths in degrees.
        chunk: points processed at once (bounds the memory to ``chunk × V``).

    Returns:
        ``(V, V)`` float64, symmetric, zero on the diagonal.

    Example:
        >>> C = np.array([[0.0, 0, 0], [np.tan(np.radians(5.0)), 0, 0]])
        >>> round(float(view_selection_scores(C, np.array([[0.0, 0, 1]]), np.ones((2, 1), bool))[0, 1]), 4)
        1.0
    """
    centres = np.asarray(centres, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    visibility = np.asarray(visibility, dtype=bool)
    num_views = centres.shape[0]
    if visibility.shape != (num_views, points.shape[0]):
        raise ValueError(f"`visibility` must have shape (V, P)={(num_views, points.shape[0])}, got {visibility.shape}")
    scores = np.zeros((num_views, num_views))
    for ref in range(num_views):
        seen = np.flatnonzero(visibility[ref])
        for start in range(0, seen.size, chunk):
            index = seen[start : start + chunk]
            rays = centres[None, :, :] - points[index, None, :]  # (n, V, 3)
            rays /= np.maximum(np.linalg.norm(rays, axis=-1, keepdims=True), 1e-12)
            cosines = np.einsum("nvc,nc->nv", rays, rays[:, ref])
            theta = np.degrees(np.arccos(np.clip(cosines, -1.0, 1.0)))
            weight = _gaussian_weight(theta, theta0, sigma_low, sigma_high) * visibility[:, index].T
            scores[ref] += weight.sum(axis=0)
        scores[ref, ref] = 0.0
    return scores
