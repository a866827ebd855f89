"""The views of an evaluation-layout scene, fitted to the network and batched per reference view.

Convention:
    A reference view is downscaled (aspect kept, half-pixel-centred, :mod:`mvsblocks.data.image_fit`)
    so its longest side is at most ``max_size``, then centre-cropped to multiples of the network's
    ``size_multiple``; ``K`` follows (``"resize"`` update, then the crop's shift). A source view of
    another size is resized to exactly the reference's network size (``x`` and ``y`` scaled apart,
    ``K`` likewise), so every view of a batch shares one ``(H, W)``. The sweep of a reference is its
    cam's ``depth_min + depth_interval · arange(depth_num)``; cams without ``depth_num`` (the two-value
    DTU cams) get ``num_depth`` planes and CasMVSNet's DTU interval factor 1.06, as
    :class:`~mvsblocks.data.MVSDataset` does. A view given a range in ``ranges`` is swept uniformly from
    its ``lo`` to its ``hi`` instead, with its cam's ``depth_num`` (or ``num_depth``) planes.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Mapping, NamedTuple, Optional, Sequence, Tuple

import numpy as np
import torch

from mvsblocks.data.image_fit import ImageFit, fit_image, plan_image_fit
from mvsblocks.data.mvs_dataset import DTU_INTERVAL_SCALE, make_depth_values
from mvsblocks.geometry import Cameras
from mvsblocks.io import CamFile, ViewPair, eval_view_files, read_cam, read_image, read_image_size, read_pair

__all__ = ["FittedView", "SceneViews", "ViewBatch"]


class FittedView(NamedTuple):
    """One view at the network resolution.

    Attributes:
        image: ``(3, H, W)`` float32 in ``[0, 1]``.
        intrinsic: ``K (3, 3)`` float32 at ``(H, W)``.
        cam: the view's cam file as stored (``K`` at the stored image resolution).
    """

    image: torch.Tensor
    intrinsic: torch.Tensor
    cam: CamFile


class ViewBatch(NamedTuple):
    """The network input for one reference view (``B = 1``).

    Attributes:
        imgs: ``(1, V, 3, H, W)``, view 0 the reference.
        cameras: :class:`~mvsblocks.geometry.Cameras` ``(1, V)`` at ``(H, W)``.
        depth_values: ``(1, D)`` the reference's sweep.
        reference: the reference view at the network resolution.
        cam: the reference's cam at the network resolution (what ``cams/`` receives).
    """

    imgs: torch.Tensor
    cameras: Cameras
    depth_values: torch.Tensor
    reference: FittedView
    cam: CamFile


class SceneViews:
    """Reads and fits the views of the scan folder ``scan_dir`` (images/, cams/, pair.txt).

    Args:
        scan_dir: the evaluation-layout scan.
        max_size: the longest side fed to the network.
        size_multiple: the network's size step (``DDRNetConfig.size_multiple``).
        stage_scales: the network's stage scales (each must map the size to whole pixels).
        num_depth: planes for cams without ``depth_num``.
        cache_size: fitted views kept in memory (a reference and its sources are read once).
        ranges: optional ``{view: (lo, hi)}`` sweeps that replace the cams' (see the module).

    Raises:
        FileNotFoundError: no ``pair.txt``; images or cams are checked when a view is read.
        DataFormatError: a malformed ``pair.txt``.
    """

    def __init__(
        self,
        scan_dir: Path,
        max_size: int,
        size_multiple: int,
        stage_scales: Sequence[float],
        num_depth: int,
        cache_size: int = 16,
        ranges: Optional[Mapping[int, Tuple[float, float]]] = None,
    ) -> None:
        self.scan_dir = Path(scan_dir).resolve()
        self.pairs: list[ViewPair] = read_pair(self.scan_dir / "pair.txt")
        self.max_size = max_size
        self.size_multiple = size_multiple
        self.stage_scales = tuple(stage_scales)
        self.num_depth = num_depth
        self.ranges = dict(ranges or {})
        self._fitted = functools.lru_cache(maxsize=cache_size)(self._read_fitted)

    @property
    def view_ids(self) -> list[int]:
        """The reference view of every ``pair.txt`` entry, in file order."""
        return [pair.ref_view for pair in self.pairs]

    def _files(self, view: int):
        return eval_view_files(self.scan_dir.parent, self.scan_dir.name, view)

    def _plan(self, view: int, out_hw: Optional[Tuple[int, int]]) -> ImageFit:
        files = self._files(view)
        in_hw = read_image_size(files.image)
        common = {"stage_scales": self.stage_scales, "size_multiple": self.size_multiple}
        what = f"{files.image} (view {view})"
        fit = plan_image_fit(in_hw, what, max_hw=(self.max_size, self.max_size), crop_to_multiple=True, **common)
        if out_hw is not None and fit.out_hw != out_hw:
            fit = plan_image_fit(in_hw, what, resize_hw=out_hw, **common)
        return fit

    def _read_fitted(self, view: int, out_hw: Optional[Tuple[int, int]]) -> FittedView:
        files = self._files(view)
        fit = self._plan(view, out_hw)
        cam = read_cam(files.cam)
        image = torch.from_numpy(read_image(files.image)).permute(2, 0, 1)
        if tuple(image.shape[1:]) != fit.in_hw:
            raise ValueError(f"{files.image}: the image header and its pixels disagree on the size")
        fitted, K = fit_image(image, torch.from_numpy(cam.intrinsic), fit)
        return FittedView(fitted, K, cam)

    def fitted_size(self, view: int) -> Tuple[int, int]:
        """``(H, W)`` of ``view`` fitted as a reference (from its image header; no pixel is read)."""
        return self._plan(int(view), None).out_hw

    def cam(self, view: int) -> CamFile:
        """The cam file of ``view`` as stored (no image is read)."""
        return read_cam(self._files(view).cam)

    def view(self, view: int, out_hw: Optional[Tuple[int, int]] = None) -> FittedView:
        """View ``view`` fitted as a reference (``out_hw=None``) or to a reference's ``out_hw``."""
        return self._fitted(int(view), out_hw)

    def sweep(self, cam: CamFile, view: Optional[int] = None) -> Tuple[torch.Tensor, CamFile]:
        """The depth hypotheses ``(D,)`` of a reference cam (of ``view``), and the cam's depth fields for them."""
        if view is not None and view in self.ranges:
            lo, hi = self.ranges[view]
            num = cam.depth_num if cam.depth_num is not None else self.num_depth
            values = make_depth_values(lo, (hi - lo) / (num - 1), num)
        elif cam.depth_num is not None:
            values = make_depth_values(cam.depth_min, cam.depth_interval, cam.depth_num)
        else:
            values = make_depth_values(cam.depth_min, cam.depth_interval, self.num_depth, DTU_INTERVAL_SCALE)
        interval = float(values[1] - values[0]) if len(values) > 1 else cam.depth_interval
        return values, cam._replace(depth_interval=interval, depth_num=len(values), depth_max=float(values[-1]))

    def batch(self, pair: ViewPair, num_views: int) -> ViewBatch:
        """The batch of reference ``pair.ref_view`` and its first ``num_views − 1`` source views.

        Raises:
            ValueError: the reference has no source view.
        """
        sources = pair.src_views[: num_views - 1]
        if not sources:
            raise ValueError(f"{self.scan_dir / 'pair.txt'}: view {pair.ref_view} has no source view")
        reference = self.view(pair.ref_view)
        out_hw = tuple(reference.image.shape[1:])
        views = [reference] + [self.view(src, out_hw) for src in sources]
        K = torch.stack([v.intrinsic for v in views])[None]
        E = torch.stack([torch.from_numpy(v.cam.extrinsic.astype(np.float32)) for v in views])[None]
        values, cam = self.sweep(reference.cam, pair.ref_view)
        cam = cam._replace(intrinsic=reference.intrinsic.double().numpy())
        imgs = torch.stack([v.image for v in views])[None]
        return ViewBatch(imgs, Cameras(K, E), values[None], reference, cam)
