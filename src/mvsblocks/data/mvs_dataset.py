"""A ``torch.utils.data.Dataset`` over the CasMVSNet folder layouts, returning the CasMVSNet batch dict.

Which scans and samples a folder offers is :mod:`mvsblocks.data.mvs_samples`; how each view is resized
and cropped to the network input is :mod:`mvsblocks.data.image_fit`.

Layouts (see :mod:`mvsblocks.io.layout` for the file names):

- ``"dtu_train"``: the MVSNet/CasMVSNet DTU training set. Its cams describe the 1/4-resolution
  160x128 images while ``Rectified`` holds 640x512 images, so ``K`` is multiplied by
  ``intrinsics_scale=4`` (first two rows, the DTU/CasMVSNet convention). Every (scan, reference view,
  light) is one sample; ``lights=(3,)`` gives the usual validation split.
- ``"eval"``: ``{scan}/images``, ``{scan}/cams``, ``{scan}/pair.txt`` with cams at the image resolution
  and optional ground truth in ``{scan}/depths`` and ``{scan}/masks`` (what
  :func:`mvsblocks.io.write_eval_layout` and :func:`mvsblocks.io.import_colmap` write).

Convention:
    View 0 is the reference, followed by the first ``num_views - 1`` source views of ``pair.txt``.
    Stage ``k`` has resolution ``stage_scales[k]`` times the image (stage1 = 1/4, stage2 = 1/2,
    stage3 = 1); its ``K`` is the image ``K`` with the first two rows multiplied by that scale, and
    its ground truth is stride-sampled (stage pixel ``i`` reads image pixel ``i / s``), which is the
    same "stride" convention. Resizing with ``max_hw`` uses half-pixel-centred interpolation and the
    matching ``"resize"`` intrinsics update; cropping shifts the principal point.

    Ground truth stored at a lower resolution than the image (the DTU ``Depths`` are 160x128 for
    640x512 images) is first brought to the image resolution by nearest sampling in the same stride
    convention, so stage1 reproduces the stored map exactly.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Optional, Sequence, Tuple, Union

import numpy as np
import torch
from torch.utils.data import Dataset

from mvsblocks.data.batches import CAMERA_FORMS
from mvsblocks.data.image_fit import ImageFit, fit_image, fit_map, plan_image_fit, stride_sample
from mvsblocks.data.mvs_samples import (
    DTU_NUM_LIGHTS,
    LAYOUTS,
    SampleSpec,
    ScanSpec,
    check_lights,
    check_sample_files,
    list_samples,
    resolve_scans,
    sample_view_files,
)
from mvsblocks.geometry import Cameras, cameras_to_casmvsnet, scale_intrinsics
from mvsblocks.io import CamFile, ViewFiles, read_cam, read_image, read_mask, read_pfm
from mvsblocks.validation import check_choice, check_positive_int

__all__ = ["DEFAULT_NUM_DEPTH", "DTU_INTERVAL_SCALE", "MVSDataset", "make_depth_values"]

#: ``D`` when neither ``num_depth`` nor the cam gives one (CasMVSNet's DTU setting).
DEFAULT_NUM_DEPTH = 192
#: CasMVSNet's DTU interval factor, the default for cams without ``depth_num`` (the two-value DTU cams).
DTU_INTERVAL_SCALE = 1.06


def make_depth_values(
    depth_min: float, depth_interval: float, num_depth: int, interval_scale: float = 1.0
) -> torch.Tensor:
    """CasMVSNet's hypotheses ``depth_min + depth_interval * interval_scale * arange(D)``, float32 ``(D,)``.

    Example:
        >>> [round(v, 2) for v in make_depth_values(425.0, 2.5, 192, 1.06)[[0, -1]].tolist()]
        [425.0, 931.15]
    """
    check_positive_int(num_depth, "num_depth")
    steps = np.arange(num_depth, dtype=np.float64)
    return torch.from_numpy((depth_min + depth_interval * interval_scale * steps).astype(np.float32))


class MVSDataset(Dataset):
    """Multi-view samples from a DTU-training or evaluation folder, as CasMVSNet batch dicts.

    Args:
        root: the dataset root.
        layout: ``"dtu_train"`` or ``"eval"`` (see the module docstring).
        scans: a list of scan names, or the path of a list file (one name per line; blank lines and
            ``#`` comments ignored). ``None`` finds every scan (``Rectified/*_train`` for DTU,
            sub-folders with a ``pair.txt`` for eval).
        num_views: ``V``, the reference plus ``V - 1`` source views.
        num_depth: ``D`` hypotheses in ``depth_values``. ``None`` (default) honours the reference cam's
            ``depth_num`` (the third value of its depth line), as the official CasMVSNet/DDR-Net
            ``general_eval.py`` loader does, and falls back to :data:`DEFAULT_NUM_DEPTH` (192) for cams
            without one. A given value is used as is.
        interval_scale: multiplies the cam's depth interval. ``None`` (default) picks it per reference
            cam: 1.0 when the cam gives ``depth_num`` (its interval is then the exact sweep spacing, as
            in the cams written by :func:`~mvsblocks.synthetic.write_synthetic_scenes`,
            :func:`~mvsblocks.io.write_eval_layout` and :func:`~mvsblocks.io.import_colmap`),
            else :data:`DTU_INTERVAL_SCALE` (1.06, CasMVSNet's DTU factor for the two-value DTU cams).
        lights: the DTU light indices (0..6) to sample; ``(3,)`` for validation. Ignored for eval.
        intrinsics_scale: multiplies the first two rows of every cam's ``K`` before anything else;
            ``None`` means 4.0 for ``"dtu_train"`` and 1.0 for ``"eval"``.
        stage_scales: the resolution of each stage relative to the image, stage1 first.
        max_hw: if given ``(H_max, W_max)``, images larger than this are downscaled (one factor, aspect
            kept) to fit.
        resize_hw: if given ``(H, W)``, every image is resized to exactly this size (x and y scaled
            separately); excludes ``max_hw``.
        crop_to_multiple: centre-crop each side down to a multiple of ``size_multiple``.
        size_multiple: the final ``H`` and ``W`` must be multiples of this (32 for the 3-stage networks).
        mask_threshold: grey level in [0, 1] above which a mask image counts as valid.
        camera_form: ``"casmvsnet"`` (the drop-in ``proj_matrices`` dict) or ``"cameras"``
            (:class:`~mvsblocks.geometry.Cameras`; collate with :func:`~mvsblocks.data.collate_mvs`).

    Each item is a dict with:

    - ``imgs``: ``(V, 3, H, W)`` float32 in [0, 1];
    - ``proj_matrices``: ``{"stage1": (V, 2, 4, 4), ...}`` float32, ``[:, 0]`` the extrinsic and
      ``[:, 1, :3, :3]`` the stage's ``K``; or, with ``camera_form="cameras"``, ``cameras``: float32
      :class:`~mvsblocks.geometry.Cameras` ``(1, V)`` at the image resolution;
    - ``depth_values``: ``(D,)`` float32;
    - ``depth`` / ``mask``: ``{"stage1": (H/4, W/4), ...}`` float32 (mask in {0, 1}), only when the
      reference view has a ground-truth depth; the mask is the mask image if present, else ``depth > 0``;
    - ``scan`` (str), ``ref_view`` (int), ``view_ids`` (``(V,)`` int64).

    The scene files are validated when the dataset is built, not when an item is read: every view a
    sample uses needs its image and a valid cam, reference views their ground-truth depth (DTU layout,
    or an eval scan with a ``depths/`` folder), ``pair.txt`` and list files must parse, and scan names
    and every path must stay inside ``root`` (:mod:`mvsblocks.io.paths`).

    Raises:
        FileNotFoundError: missing pair/cam/image/depth/list files (naming the scan, view and path).
        DataFormatError: (a ``ValueError``) a malformed ``pair.txt``, cam or list file, naming the file
            and line; images, depths and masks raise it when an item reads them.
        ValueError: bad arguments, a scan name or path that leaves ``root``, too few source views in
            ``pair.txt``, or a final image size that is not a multiple of ``size_multiple`` (the
            message suggests ``max_hw`` / ``crop_to_multiple``).

    Example:
        >>> import tempfile
        >>> from mvsblocks.io import write_eval_layout
        >>> K = np.array([[40.0, 0, 47.5], [0, 40, 31.5], [0, 0, 1]])
        >>> E = np.stack([np.eye(4)] * 3); E[:, 0, 3] = [0.0, -1.0, -2.0]
        >>> root = tempfile.mkdtemp()
        >>> _ = write_eval_layout(root, "toy", np.zeros((3, 64, 96, 3)), np.stack([K] * 3), E, 5.0, 0.1, 32)
        >>> item = MVSDataset(root, "eval", ["toy"], num_views=3, num_depth=32, interval_scale=1.0)[0]
        >>> item["imgs"].shape, item["proj_matrices"]["stage1"].shape, item["depth_values"].shape
        (torch.Size([3, 3, 64, 96]), torch.Size([3, 2, 4, 4]), torch.Size([32]))

        DTU training data: ``MVSDataset("dtu_training", "dtu_train", "lists/dtu/train.txt")``; validation
        with ``lights=(3,)``.
    """

    def __init__(
        self,
        root: Union[str, Path],
        layout: str = "eval",
        scans: ScanSpec = None,
        *,
        num_views: int = 5,
        num_depth: Optional[int] = None,
        interval_scale: Optional[float] = None,
        lights: Sequence[int] = tuple(range(DTU_NUM_LIGHTS)),
        intrinsics_scale: Optional[float] = None,
        stage_scales: Sequence[float] = (0.25, 0.5, 1.0),
        max_hw: Optional[Tuple[int, int]] = None,
        resize_hw: Optional[Tuple[int, int]] = None,
        crop_to_multiple: bool = False,
        size_multiple: int = 32,
        mask_threshold: float = 10.0 / 255.0,
        camera_form: str = "casmvsnet",
    ) -> None:
        check_choice(layout, "layout", LAYOUTS)
        check_choice(camera_form, "camera_form", CAMERA_FORMS)
        check_positive_int(num_views, "num_views")
        check_positive_int(size_multiple, "size_multiple")
        if num_depth is not None:
            check_positive_int(num_depth, "num_depth")
        if interval_scale is not None and not (isinstance(interval_scale, (int, float)) and interval_scale > 0):
            raise ValueError(f"`interval_scale` must be > 0 (or None: from the cams), got {interval_scale!r}")
        for name, size in (("max_hw", max_hw), ("resize_hw", resize_hw)):
            if size is not None and (len(size) != 2 or min(size) < 1):
                raise ValueError(f"`{name}` must be (H, W) with positive sizes, got {size!r}")
        if max_hw is not None and resize_hw is not None:
            raise ValueError("pass either `max_hw` or `resize_hw`, not both")
        if not stage_scales or any(not 0 < s <= 1 for s in stage_scales):
            raise ValueError(f"`stage_scales` must be non-empty scales in (0, 1], got {tuple(stage_scales)!r}")
        self.root = Path(root)
        if not self.root.is_dir():
            raise FileNotFoundError(f"{self.root} is not a dataset folder")
        self.layout = layout
        self.num_views = num_views
        self.num_depth = num_depth
        self.interval_scale = None if interval_scale is None else float(interval_scale)
        self.intrinsics_scale = float(
            intrinsics_scale if intrinsics_scale is not None else (4.0 if layout == "dtu_train" else 1.0)
        )
        self.stage_scales = tuple(float(s) for s in stage_scales)
        self.max_hw = None if max_hw is None else (int(max_hw[0]), int(max_hw[1]))
        self.resize_hw = None if resize_hw is None else (int(resize_hw[0]), int(resize_hw[1]))
        self.crop_to_multiple = bool(crop_to_multiple)
        self.size_multiple = size_multiple
        self.mask_threshold = float(mask_threshold)
        self.camera_form = camera_form
        self.lights = check_lights(lights) if layout == "dtu_train" else (0,)
        self.scans = resolve_scans(self.root, layout, scans)
        self._samples = tuple(list_samples(self.root, layout, self.scans, num_views, self.lights))
        check_sample_files(self.root, layout, self._samples)

    @property
    def samples(self) -> Tuple[SampleSpec, ...]:
        """Every sample, in item order: ``(scan, ref_view, src_views, light)``."""
        return self._samples

    def __len__(self) -> int:
        return len(self._samples)

    def __getitem__(self, index: int) -> Dict[str, Any]:
        if not -len(self) <= index < len(self):
            raise IndexError(f"sample index {index} is out of range [0, {len(self)})")
        sample = self._samples[index]
        view_ids = (sample.ref_view, *sample.src_views)
        images, intrinsics, extrinsics = [], [], []
        ref_cam: Optional[CamFile] = None
        ref_fit: Optional[ImageFit] = None
        for position, view in enumerate(view_ids):
            files = sample_view_files(self.root, self.layout, sample, view)
            image, cam, fit, K = self._load_view(files, sample.scan, view)
            if position == 0:
                ref_cam, ref_fit, ref_files = cam, fit, files
            elif fit.out_hw != ref_fit.out_hw:
                raise ValueError(
                    f"scan {sample.scan!r}: view {view} is {fit.out_hw} but reference view "
                    f"{sample.ref_view} is {ref_fit.out_hw}; all views must share one size"
                )
            images.append(image)
            intrinsics.append(K)
            extrinsics.append(torch.from_numpy(cam.extrinsic.astype(np.float32)))
        cameras = Cameras(torch.stack(intrinsics)[None], torch.stack(extrinsics)[None])
        if self.camera_form == "cameras":
            views: Dict[str, Any] = {"cameras": cameras}
        else:
            proj = cameras_to_casmvsnet(cameras, self.stage_scales, mode="stride")
            views = {"proj_matrices": {key: value[0] for key, value in proj.items()}}
        item: Dict[str, Any] = {
            "imgs": torch.stack(images),
            **views,
            "depth_values": self._depth_values(ref_cam),
            "scan": sample.scan,
            "ref_view": int(sample.ref_view),
            "view_ids": torch.tensor(view_ids, dtype=torch.int64),
        }
        if ref_files.depth is not None:
            item["depth"], item["mask"] = self._ground_truth(ref_files, ref_fit)
        return item

    def _load_view(
        self, files: ViewFiles, scan: str, view: int
    ) -> Tuple[torch.Tensor, CamFile, ImageFit, torch.Tensor]:
        image = read_image(files.image)
        cam = read_cam(files.cam)
        fit = plan_image_fit(
            image.shape[:2],
            f"{files.image} (scan {scan!r}, view {view})",
            stage_scales=self.stage_scales,
            size_multiple=self.size_multiple,
            max_hw=self.max_hw,
            resize_hw=self.resize_hw,
            crop_to_multiple=self.crop_to_multiple,
        )
        K = scale_intrinsics(torch.from_numpy(cam.intrinsic), self.intrinsics_scale, mode="stride")
        tensor, K = fit_image(torch.from_numpy(image).permute(2, 0, 1), K, fit)
        return tensor, cam, fit, K

    def _depth_values(self, cam: CamFile) -> torch.Tensor:
        num_depth = self.num_depth if self.num_depth is not None else (cam.depth_num or DEFAULT_NUM_DEPTH)
        scale = self.interval_scale
        if scale is None:
            scale = 1.0 if cam.depth_num is not None else DTU_INTERVAL_SCALE
        return make_depth_values(cam.depth_min, cam.depth_interval, num_depth, scale)

    def _ground_truth(self, files: ViewFiles, fit: ImageFit) -> Tuple[Dict[str, torch.Tensor], Dict[str, torch.Tensor]]:
        depth = read_pfm(files.depth)
        if depth.ndim != 2:
            raise ValueError(f"{files.depth}: expected a grey (Pf) depth map, got shape {depth.shape}")
        if files.mask is not None:
            mask = read_mask(files.mask, self.mask_threshold)
            if mask.shape != depth.shape:
                raise ValueError(f"{files.mask}: mask is {mask.shape} but depth {files.depth} is {depth.shape}")
        else:
            mask = depth > 0
        depth = fit_map(depth, fit, files.depth)
        mask = fit_map(mask, fit, files.depth)
        depths, masks = {}, {}
        for index, scale in enumerate(self.stage_scales):
            key = f"stage{index + 1}"
            hw = (round(fit.out_hw[0] * scale), round(fit.out_hw[1] * scale))
            depths[key] = torch.from_numpy(np.ascontiguousarray(stride_sample(depth, hw), dtype=np.float32))
            masks[key] = torch.from_numpy(np.ascontiguousarray(stride_sample(mask, hw), dtype=np.float32))
        return depths, masks
