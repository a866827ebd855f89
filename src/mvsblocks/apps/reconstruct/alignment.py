"""Align an SfM model to ground truth: the similarity fitted to the camera centres (Umeyama, 1991).

An SfM model is known only up to scale, rotation and translation. :func:`fit_similarity` finds the
``s, R, t`` minimising ``Σ ||s R a_i + t − b_i||²`` over corresponding points (the camera centres of the
model ``a`` and of the ground truth ``b``); :func:`align_extrinsics` carries world→camera extrinsics of the
model into the ground-truth frame, where depth is ``s`` times the model's.

Convention:
    Extrinsics are world→camera ``(V, 4, 4)``; ``X_gt = s R X_model + t``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["Similarity", "align_extrinsics", "camera_centres", "fit_camera_similarity", "fit_similarity"]


class Similarity(NamedTuple):
    """``X_gt = scale · rotation @ X_model + translation``.

    Attributes:
        scale: ``s > 0``.
        rotation: ``R (3, 3)``, a proper rotation.
        translation: ``t (3,)``.
        rms: root-mean-square residual of the fitted points, in ground-truth units.
    """

    scale: float
    rotation: np.ndarray
    translation: np.ndarray
    rms: float

    def apply(self, points: np.ndarray) -> np.ndarray:
        """``(N, 3)`` model points in the ground-truth frame."""
        return self.scale * np.asarray(points, dtype=np.float64) @ self.rotation.T + self.translation


def camera_centres(extrinsics: np.ndarray) -> np.ndarray:
    """``(V, 3)`` world positions of the cameras of world→camera ``extrinsics (V, 4, 4)``."""
    E = np.asarray(extrinsics, dtype=np.float64)
    return -np.einsum("vji,vj->vi", E[:, :3, :3], E[:, :3, 3])


def fit_similarity(source: np.ndarray, target: np.ndarray) -> Similarity:
    """The least-squares similarity taking ``source (N, 3)`` onto ``target (N, 3)`` (Umeyama's closed form).

    Raises:
        ValueError: shapes differ, fewer than 2 points, or the source points all coincide.

    Example:
        >>> a = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
        >>> fit = fit_similarity(a, 2 * a + 5)
        >>> round(fit.scale, 6), np.allclose(fit.apply(a), 2 * a + 5)
        (2.0, True)
    """
    a, b = np.asarray(source, dtype=np.float64), np.asarray(target, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"`source` and `target` must both be (N, 3), got {a.shape} and {b.shape}")
    if a.shape[0] < 2:
        raise ValueError(f"a similarity needs at least 2 corresponding points, got {a.shape[0]}")
    mean_a, mean_b = a.mean(0), b.mean(0)
    da, db = a - mean_a, b - mean_b
    var_a = float((da**2).sum(1).mean())
    if var_a <= 1e-24:
        raise ValueError("the `source` points all coincide: no scale can be fitted")
    U, S, Vt = np.linalg.svd(db.T @ da / a.shape[0])
    sign = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0])
    R = U @ sign @ Vt
    s = float(np.trace(np.diag(S) @ sign) / var_a)
    t = mean_b - s * R @ mean_a
    rms = float(np.sqrt(((s * a @ R.T + t - b) ** 2).sum(1).mean()))
    return Similarity(s, R, t, rms)


def _axis_points(extrinsics: np.ndarray) -> np.ndarray:
    """Centres, and points one rig radius along each camera's viewing (z) and down (y) axes."""
    E = np.asarray(extrinsics, dtype=np.float64)
    centres = camera_centres(E)
    radius = float(np.sqrt(((centres - centres.mean(0)) ** 2).sum(1).mean()))
    return np.concatenate([centres, centres + radius * E[:, 2, :3], centres + radius * E[:, 1, :3]])


def fit_camera_similarity(model_extrinsics: np.ndarray, true_extrinsics: np.ndarray) -> Similarity:
    """The similarity from an SfM model's cameras to the true ones: centres, and the cameras' axes.

    Camera centres alone leave the rotation about their line free when they are (nearly) collinear, as on
    a straight or gently curved rig; each camera also contributes a point one rig radius (the RMS distance
    of the centres to their mean, in each frame's units) along its viewing axis and one along its image
    ``y`` axis, which fixes it. The ``rms`` residual is over all these points.

    Example:
        >>> E = np.repeat(np.eye(4)[None], 3, axis=0); E[:, 0, 3] = [0.0, -1.0, -2.0]   # a straight rig
        >>> fit = fit_camera_similarity(E, align_extrinsics(E, Similarity(3.0, np.eye(3), np.ones(3), 0.0)))
        >>> round(fit.scale, 6), bool(np.allclose(fit.rotation, np.eye(3)))
        (3.0, True)
    """
    return fit_similarity(_axis_points(model_extrinsics), _axis_points(true_extrinsics))


def align_extrinsics(extrinsics: np.ndarray, similarity: Similarity) -> np.ndarray:
    """World→camera ``(V, 4, 4)`` of the model cameras in the ground-truth frame (same image, depth × s).

    Example:
        >>> E = np.eye(4)[None]; E[0, 0, 3] = -1.0                      # a camera at x = 1
        >>> fit = Similarity(2.0, np.eye(3), np.array([0.0, 0, 3]), 0.0)
        >>> (camera_centres(align_extrinsics(E, fit)) + 0.0).round(6).tolist()
        [[2.0, 0.0, 3.0]]
    """
    E = np.asarray(extrinsics, dtype=np.float64)
    s, R, t = similarity.scale, similarity.rotation, similarity.translation
    out = np.repeat(np.eye(4)[None], E.shape[0], axis=0)
    rotation = E[:, :3, :3] @ R.T
    out[:, :3, :3] = rotation
    out[:, :3, 3] = s * E[:, :3, 3] - rotation @ t
    return out
