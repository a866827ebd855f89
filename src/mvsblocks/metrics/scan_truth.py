"""Ground truth from a scan in the evaluation layout: on a prediction's pixel grid, and as a point cloud.

- :func:`gt_on_prediction_grid`: a GT depth map and mask brought to a predicted depth map's grid. When the
  reconstruction and the scan both have ``cams/{view}_cam.txt`` (of one pose), through
  :func:`~mvsblocks.metrics.resample.resample_to_camera`: the nearest GT pixel along each predicted
  pixel's ray, invalid outside the GT image or where the GT mask is off. So a reconstruction made with
  ``reconstruct --max-size`` (downscaled, then centre-cropped to multiples of 32, its cams written at
  that resolution) is scored against full-size GT, reading exactly the GT pixels that the data pipeline
  (:func:`mvsblocks.data.image_fit.fit_map`) gives a network at that size. Without cams, a GT of the
  same shape is used as is and one an integer factor larger is subsampled by that stride.
- :func:`gt_cloud_from_depths`: the GT depth maps back-projected with their cams (where valid), for a
  scan that has no GT cloud of its own (a ``mvsblocks generate`` scene).

A cam is at the resolution of its ``images/{view}`` file when there is one; a map of another size
(e.g. DTU's quarter-size training depths) is on that image in the stride convention (map pixel ``i`` on
image pixel ``i * image / map``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Union

import numpy as np
import torch

from mvsblocks.geometry import depth_to_points, scale_intrinsics
from mvsblocks.io import CamFile, read_cam, read_image_size, read_mask, read_pfm
from mvsblocks.metrics.pointcloud import downsample_points
from mvsblocks.metrics.resample import resample_to_camera
from mvsblocks.validation import MissingPathError

__all__ = ["cams_root", "existing_folder", "gt_cloud_from_depths", "gt_on_prediction_grid"]

PathLike = Union[str, Path]


def existing_folder(path: PathLike, sub: str, what: str) -> Path:
    """``path/sub`` when that folder exists (a reconstruction or scan folder), else ``path`` itself.

    Raises:
        FileNotFoundError: ``path`` is not a folder (the message names it ``what``).
    """
    path = Path(path)
    if not path.is_dir():
        raise MissingPathError(f"`{what}` must be a folder, got {str(path)!r}", argument=what, expected="folder")
    return path / sub if (path / sub).is_dir() else path


def _cam(root: Path, view: str) -> Optional[CamFile]:
    """The cam of ``view`` in ``root/cams/`` (a reconstruction or scan folder), or ``None``."""
    file = root / "cams" / f"{view}_cam.txt"
    return read_cam(file) if file.is_file() else None


def _grid_intrinsic(root: Path, view: str, cam: CamFile, shape: tuple[int, ...]) -> np.ndarray:
    """``K`` of ``cam`` on the grid of a ``shape`` map: the cam's own, or (when ``root/images/`` holds the
    view at another size) brought to the map in the stride convention (map pixel ``i`` on image pixel
    ``i * image / map``, as :func:`mvsblocks.data.image_fit.fit_map` reads a smaller GT map)."""
    for suffix in (".jpg", ".png"):
        image = root / "images" / f"{view}{suffix}"
        if image.is_file():
            height, width = read_image_size(image)
            if (height, width) != tuple(shape):
                scale = (shape[1] / width, shape[0] / height)
                return scale_intrinsics(torch.from_numpy(cam.intrinsic), scale, mode="stride").numpy()
            break
    return cam.intrinsic


def _match(gt: np.ndarray, shape: tuple[int, ...], name: str) -> np.ndarray:
    """GT at the prediction's ``shape`` without cams: as is, or subsampled by an integer stride (i <-> i * s)."""
    if gt.shape == shape:
        return gt
    stride = gt.shape[0] // shape[0] if shape[0] else 0
    if stride > 1 and gt.shape == (shape[0] * stride, shape[1] * stride):
        return gt[::stride, ::stride]
    raise ValueError(
        f"{name}: prediction {shape} and GT {gt.shape} differ (and not by an integer factor); with "
        f"cams/{name}_cam.txt in both the reconstruction and the GT scan the GT is resampled to the prediction"
    )


def gt_on_prediction_grid(
    view: str, shape: tuple[int, ...], gt: np.ndarray, mask: np.ndarray, roots: tuple[Path, Path]
) -> tuple[np.ndarray, np.ndarray, bool]:
    """(GT depth, GT mask) on the grid of a prediction of ``shape`` (see the module), and whether resampled.

    Args:
        view: the view's name (``00000003``): its cams are ``cams/{view}_cam.txt`` under each root.
        shape: the predicted depth map's ``(h, w)``.
        gt: ``(H, W)`` GT depth.
        mask: ``(H, W)`` bool GT mask (its own size may differ from ``gt``'s, on the same image).
        roots: the folders holding ``cams/`` (and ``images/``) of the prediction and of the GT.

    Returns:
        ``(h, w)`` GT depth (0 where the ray leaves the GT image), ``(h, w)`` bool mask (off there too),
        and ``True`` when they were resampled through the cams (``False``: as is, or an integer stride).

    Raises:
        ValueError: the two cams differ in pose, or (without cams) the shapes differ by no integer factor.
    """
    pred_cam, gt_cam = _cam(roots[0], view), _cam(roots[1], view)
    if pred_cam is None or gt_cam is None:
        return _match(gt, shape, view), _match(mask, shape, view), False
    if not np.allclose(pred_cam.extrinsic, gt_cam.extrinsic, rtol=1e-5, atol=1e-6):
        raise ValueError(
            f"{view}: the prediction's cam and the GT cam differ in their extrinsic (the pose); the GT is "
            f"resampled between cams of one pose only ({roots[0] / 'cams'} vs {roots[1] / 'cams'})"
        )
    pred_K = _grid_intrinsic(roots[0], view, pred_cam, shape)
    gt_K = _grid_intrinsic(roots[1], view, gt_cam, gt.shape)
    if gt.shape == shape and mask.shape == shape and np.allclose(pred_K, gt_K, rtol=1e-7, atol=1e-9):
        return gt, mask, False
    depth, inside = resample_to_camera(gt, gt_K, pred_K, shape, fill=0.0)
    mask_K = gt_K if mask.shape == gt.shape else _grid_intrinsic(roots[1], view, gt_cam, mask.shape)
    resampled_mask, _ = resample_to_camera(mask, mask_K, pred_K, shape, fill=False)
    return depth, resampled_mask & inside, True


def cams_root(path: Path) -> Path:
    """The folder of ``cams/``: ``path`` (a scan or reconstruction), its parent for a ``depths/`` folder given
    directly when that parent has ``cams/``, else ``path`` (a bare folder of ``.pfm``: no cams)."""
    if not (path / "depths").is_dir() and path.name == "depths" and (path.parent / "cams").is_dir():
        return path.parent
    return path


def gt_cloud_from_depths(
    gt_dir: PathLike, mask_dir: Optional[PathLike] = None, *, density: float = 0.0
) -> torch.Tensor:
    """A GT cloud: the GT depth maps of a scan back-projected with its cams, where valid.

    Every ``depths/{view}.pfm`` with a ``cams/{view}_cam.txt`` contributes its valid pixels (the mask
    ``masks/{view}.png`` on, when there is one; a finite depth ``> 0``) as world points
    (:func:`mvsblocks.geometry.depth_to_points`, pixel centres, in float64), views in name order; the
    union is then thinned at ``density`` (:func:`~mvsblocks.metrics.downsample_points`), so a surface
    seen by several views is not counted several times over.

    Args:
        gt_dir: a scan in the evaluation layout (``depths/``, ``cams/``, optional ``masks/`` and
            ``images/``; a cam at its image's size is brought to a smaller depth map's grid in the stride
            convention).
        mask_dir: a folder of ``{view}.png`` masks (default: the scan's ``masks/``).
        density: the thinning distance, in scene units (0: keep every point).

    Returns:
        ``(M, 3)`` float64 world points.

    Raises:
        FileNotFoundError: ``gt_dir`` is not a folder, or no depth map there has a cam.
        ValueError: a mask of another shape than its depth map.

    Example:
        >>> import tempfile
        >>> from mvsblocks.io import write_cam, write_pfm
        >>> scan = Path(tempfile.mkdtemp())
        >>> write_pfm(scan / "depths" / "00000000.pfm", np.full((2, 2), 5.0))
        >>> write_cam(scan / "cams" / "00000000_cam.txt", CamFile(np.eye(4), np.eye(3), 1.0, 1.0))
        >>> gt_cloud_from_depths(scan)[:, 2].tolist()  # four points at z = 5
        [5.0, 5.0, 5.0, 5.0]
    """
    depths = existing_folder(gt_dir, "depths", "gt_dir")
    root = cams_root(Path(gt_dir))
    masks = Path(mask_dir) if mask_dir is not None else root / "masks"
    clouds = [_view_points(file, root, masks) for file in sorted(depths.glob("*.pfm"))]
    clouds = [points for points in clouds if points is not None]
    if not clouds:
        raise FileNotFoundError(f"no GT depth map in {str(depths)!r} has a cam in {str(root / 'cams')!r}")
    points = torch.cat(clouds)
    return downsample_points(points, density) if density > 0 else points


def _view_points(file: Path, root: Path, masks: Path) -> Optional[torch.Tensor]:
    """The valid pixels of one GT depth map as ``(n, 3)`` world points (``None`` without a cam)."""
    cam = _cam(root, file.stem)
    if cam is None:
        return None
    depth = read_pfm(file).astype(np.float64)
    mask_file = masks / f"{file.stem}.png"
    valid = np.isfinite(depth) & (depth > 0)
    if mask_file.is_file():
        mask = read_mask(mask_file)
        if mask.shape != depth.shape:
            raise ValueError(f"{mask_file}: mask {mask.shape} and depth map {depth.shape} differ in shape")
        valid &= mask
    K = torch.from_numpy(np.asarray(_grid_intrinsic(root, file.stem, cam, depth.shape), dtype=np.float64))
    E = torch.from_numpy(np.asarray(cam.extrinsic, dtype=np.float64))
    world = depth_to_points(torch.from_numpy(np.where(valid, depth, 1.0))[None], K[None], E[None])[0]
    return world[torch.from_numpy(valid)]
