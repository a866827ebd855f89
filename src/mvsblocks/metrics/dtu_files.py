"""The DTU evaluation's auxiliary files: the observation-mask volume and the ground plane.

Following the published description of the DTU MVS evaluation (Aanæs et al., IJCV 2016, and the
``ObsMask`` / ``Plane`` files that ship with the point clouds):

- ``ObsMask/ObsMask{scan}_10.mat`` holds ``BB`` (2 x 3: the volume's lower and upper corner, mm),
  ``Res`` (the voxel side, mm) and ``ObsMask`` (an X x Y x Z boolean volume of the voxels some camera
  observed). Voxel ``(i, j, k)`` is centred at ``BB[0] + (i, j, k) * Res``; a point belongs to the voxel
  whose centre is nearest (coordinates rounded), and is **observed** when that voxel lies inside the
  volume and is set. Only observed prediction points enter the accuracy.
- ``ObsMask/Plane{scan}.mat`` holds ``P``, a plane ``(a, b, c, d)``: a point is **above** it where
  ``a x + b y + c z + d > 0``. Only GT points above the plane enter the completeness (the table the
  objects stand on is not part of the reconstruction target).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple, Union

import numpy as np
import torch

from mvsblocks.io.errors import DataFormatError
from mvsblocks.metrics.nearest import as_points, require_scipy

__all__ = [
    "ObservationMask",
    "check_observation_mask",
    "load_dtu_observation_mask",
    "load_dtu_plane",
    "points_above_plane",
    "points_in_observation_mask",
]


class ObservationMask(NamedTuple):
    """An observation-mask volume.

    Attributes:
        mask: ``(X, Y, Z)`` bool, the observed voxels.
        bounds: ``(2, 3)`` float64, the lower and upper corner (row 0 is the centre of voxel 0).
        resolution: the voxel side, > 0.
    """

    mask: np.ndarray
    bounds: np.ndarray
    resolution: float


def _field(content: dict, key: str, path: Union[str, Path]) -> np.ndarray:
    if key not in content:
        found = sorted(k for k in content if not k.startswith("__"))
        raise DataFormatError(path, f"expected a variable {key!r}, found {found}")
    return np.asarray(content[key])


def _loadmat(path: Union[str, Path]) -> dict:
    io = require_scipy("scipy.io")
    if not Path(path).is_file():
        raise FileNotFoundError(f"no such file: {path}")
    try:
        return io.loadmat(str(path))
    except Exception as error:  # scipy raises ValueError, IndexError, ... on a malformed file
        raise DataFormatError(path, f"not a readable .mat file ({error})") from error


def check_observation_mask(value: Any) -> ObservationMask:
    """``value`` as an :class:`ObservationMask` with checked shapes (a ``ValueError`` names the field)."""
    if not isinstance(value, ObservationMask):
        raise TypeError(f"`observation_mask` must be an ObservationMask, got {type(value).__name__}")
    mask, bounds = np.asarray(value.mask), np.asarray(value.bounds, dtype=np.float64)
    if mask.ndim != 3:
        raise ValueError(f"`observation_mask.mask` must be 3-D (X, Y, Z), got shape {mask.shape}")
    if bounds.shape != (2, 3) or not np.isfinite(bounds).all():
        raise ValueError(f"`observation_mask.bounds` must be a finite (2, 3) array, got shape {bounds.shape}")
    resolution = float(value.resolution)
    if not (np.isfinite(resolution) and resolution > 0):
        raise ValueError(f"`observation_mask.resolution` must be a finite number > 0, got {resolution}")
    return ObservationMask(mask.astype(bool), bounds, resolution)


def load_dtu_observation_mask(path: Union[str, Path]) -> ObservationMask:
    """Read an ``ObsMask*.mat`` file (variables ``BB``, ``Res``, ``ObsMask``; needs scipy).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        DataFormatError: (a ``ValueError``) a variable is missing or has the wrong shape.
        ImportError: scipy is not installed.

    Example:
        >>> import os, tempfile, scipy.io
        >>> f = os.path.join(tempfile.mkdtemp(), "ObsMask1_10.mat")
        >>> scipy.io.savemat(f, {"BB": [[0, 0, 0], [1, 1, 1]], "Res": 1.0, "ObsMask": np.ones((2, 2, 2), bool)})
        >>> load_dtu_observation_mask(f).mask.shape
        (2, 2, 2)
    """
    content = _loadmat(path)
    raw = ObservationMask(_field(content, "ObsMask", path), _field(content, "BB", path), 0.0)
    resolution = _field(content, "Res", path)
    if resolution.size != 1:
        raise DataFormatError(path, f"`Res` must be one number, got shape {resolution.shape}")
    try:
        return check_observation_mask(raw._replace(resolution=float(resolution.reshape(()))))
    except ValueError as error:
        raise DataFormatError(path, str(error)) from error


def load_dtu_plane(path: Union[str, Path]) -> torch.Tensor:
    """Read a ``Plane*.mat`` file: the ``(4,)`` float64 plane ``P = (a, b, c, d)`` (needs scipy).

    Example:
        >>> import os, tempfile, scipy.io
        >>> f = os.path.join(tempfile.mkdtemp(), "Plane1.mat")
        >>> scipy.io.savemat(f, {"P": [[0.0], [0.0], [1.0], [-5.0]]})
        >>> load_dtu_plane(f).tolist()
        [0.0, 0.0, 1.0, -5.0]
    """
    plane = _field(_loadmat(path), "P", path).astype(np.float64).reshape(-1)
    if plane.shape != (4,) or not np.isfinite(plane).all():
        raise DataFormatError(path, f"`P` must be 4 finite numbers (a, b, c, d), got shape {plane.shape}")
    return torch.from_numpy(plane)


def points_above_plane(points: Any, plane: Any) -> torch.Tensor:
    """``(N,)`` bool: ``a x + b y + c z + d > 0`` for each of the ``(N, 3)`` points.

    Example:
        >>> points_above_plane([[0, 0, 6.0], [0, 0, 4.0]], [0, 0, 1, -5]).tolist()
        [True, False]
    """
    points = as_points(points, "points")
    plane = torch.as_tensor(np.asarray(plane, dtype=np.float64).reshape(-1)).to(points.device)
    if plane.shape != (4,):
        raise ValueError(f"`ground_plane` must be 4 numbers (a, b, c, d), got shape {tuple(plane.shape)}")
    return points @ plane[:3] + plane[3] > 0


def points_in_observation_mask(points: Any, observation_mask: ObservationMask) -> torch.Tensor:
    """``(N,)`` bool: the ``(N, 3)`` points that fall in an observed voxel (non-finite points never do).

    Example:
        >>> volume = ObservationMask(np.array([True, False]).reshape(2, 1, 1), np.zeros((2, 3)), 1.0)
        >>> points_in_observation_mask([[0.4, 0, 0], [0.6, 0, 0], [-0.6, 0, 0]], volume).tolist()
        [True, False, False]
    """
    volume = check_observation_mask(observation_mask)
    points = as_points(points, "points").cpu().numpy()
    inside = np.zeros(points.shape[0], dtype=bool)
    finite = np.isfinite(points).all(axis=1)
    voxels = np.rint((points[finite] - volume.bounds[0]) / volume.resolution)
    shape = np.array(volume.mask.shape)
    within = ((voxels >= 0) & (voxels < shape)).all(axis=1)
    index = voxels[within].astype(np.int64)
    hits = np.zeros(voxels.shape[0], dtype=bool)
    hits[within] = volume.mask[index[:, 0], index[:, 1], index[:, 2]]
    inside[finite] = hits
    return torch.from_numpy(inside)
