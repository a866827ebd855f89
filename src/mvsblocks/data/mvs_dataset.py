"""A ``torch.utils.data.Dataset`` over the CasMVSNet folder layouts, returning the CasMVSNet batch dict.

Layouts (see :mod:`mvsblocks.data.io.layout` for the file names):

- ``"dtu_train"``: the MVSNet/CasMVSNet DTU training set. Its cams describe the 1/4-resolution
  160x128 images while ``Rectified`` holds 640x512 images, so ``K`` is multiplied by
  ``intrinsics_scale=4`` (first two rows, the DTU/CasMVSNet convention). Every (scan, reference view,
  light) is one sample; ``lights=(3,)`` gives the usual validation split.
- ``"eval"``: ``{scan}/images``, ``{scan}/cams``, ``{scan}/pair.txt`` with cams at the image resolution
  and optional ground truth in ``{scan}/depths`` and ``{scan}/masks`` (what
  :func:`mvsblocks.data.io.write_eval_layout` and :func:`mvsblocks.data.io.import_colmap` write).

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

import logging
import math
from pathlib import Path
from typing import Any, Dict, List, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import Dataset

from mvsblocks._checks import check_choice, check_positive_int
from mvsblocks.data.io import (
    CamFile,
    ViewFiles,
    dtu_pair_file,
    dtu_view_files,
    eval_pair_file,
    eval_view_files,
    read_cam,
    read_image,
    read_mask,
    read_pair,
    read_pfm,
)
from mvsblocks.geometry import Cameras, cameras_to_casmvsnet, scale_intrinsics

__all__ = ["MVSDataset", "make_depth_values", "stride_sample"]

logger = logging.getLogger(__name__)

_LAYOUTS = ("dtu_train", "eval")
_DTU_LIGHTS = 7
ScanSpec = Union[str, Path, Sequence[str], None]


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


def stride_sample(array: np.ndarray, out_hw: Tuple[int, int]) -> np.ndarray:
    """Nearest sampling in the stride convention: output pixel ``i`` reads input ``round(i * in / out)``.

    For an integer downsampling factor ``r`` this is ``array[::r, ::r]``; for upsampling it repeats
    the nearest input pixel.

    Args:
        array: ``(H, W, ...)``.
        out_hw: the output ``(h, w)``.

    Returns:
        ``(h, w, ...)``.

    Example:
        >>> stride_sample(np.arange(16).reshape(4, 4), (2, 2)).tolist()
        [[0, 2], [8, 10]]
    """
    rows = _nearest_index(array.shape[0], out_hw[0], half_pixel=False)
    cols = _nearest_index(array.shape[1], out_hw[1], half_pixel=False)
    return array[rows][:, cols]


def _nearest_index(size_in: int, size_out: int, half_pixel: bool) -> np.ndarray:
    """Nearest input indices for stride (``i * r``) or half-pixel (``(i + 0.5) * r - 0.5``) centres."""
    ratio = size_in / size_out
    position = np.arange(size_out) * ratio if not half_pixel else (np.arange(size_out) + 0.5) * ratio - 0.5
    return np.clip(np.floor(position + 0.5).astype(np.int64), 0, size_in - 1)


class _Sample(NamedTuple):
    scan: str
    ref_view: int
    src_views: Tuple[int, ...]
    light: int


class _Fit(NamedTuple):
    """How an image of ``in_hw`` becomes the network input: resize to ``resized_hw``, then crop."""

    in_hw: Tuple[int, int]
    resized_hw: Tuple[int, int]
    top: int
    left: int
    out_hw: Tuple[int, int]


class MVSDataset(Dataset):
    """Multi-view samples from a DTU-training or evaluation folder, as CasMVSNet batch dicts.

    Args:
        root: the dataset root.
        layout: ``"dtu_train"`` or ``"eval"`` (see the module docstring).
        scans: a list of scan names, or the path of a list file (one name per line; blank lines and
            ``#`` comments ignored). ``None`` finds every scan (``Rectified/*_train`` for DTU,
            sub-folders with a ``pair.txt`` for eval).
        num_views: ``V``, the reference plus ``V - 1`` source views.
        num_depth: ``D`` hypotheses in ``depth_values``; ``None`` reads ``depth_num`` from the reference cam.
        interval_scale: multiplies the cam's depth interval (CasMVSNet: 1.06 on DTU).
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

    Each item is a dict with:

    - ``imgs``: ``(V, 3, H, W)`` float32 in [0, 1];
    - ``proj_matrices``: ``{"stage1": (V, 2, 4, 4), ...}`` float32, ``[:, 0]`` the extrinsic and
      ``[:, 1, :3, :3]`` the stage's ``K``;
    - ``depth_values``: ``(D,)`` float32;
    - ``depth`` / ``mask``: ``{"stage1": (H/4, W/4), ...}`` float32 (mask in {0, 1}), only when the
      reference view has a ground-truth depth; the mask is the mask image if present, else ``depth > 0``;
    - ``scan`` (str), ``ref_view`` (int), ``view_ids`` (``(V,)`` int64).

    Raises:
        FileNotFoundError: missing pair/cam/image/list files (naming the path).
        ValueError: bad arguments, too few source views in ``pair.txt``, or a final image size that is
            not a multiple of ``size_multiple`` (the message suggests ``max_hw`` / ``crop_to_multiple``).

    Example:
        >>> import tempfile
        >>> from mvsblocks.data.io import write_eval_layout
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
        num_depth: Optional[int] = 192,
        interval_scale: float = 1.06,
        lights: Sequence[int] = tuple(range(_DTU_LIGHTS)),
        intrinsics_scale: Optional[float] = None,
        stage_scales: Sequence[float] = (0.25, 0.5, 1.0),
        max_hw: Optional[Tuple[int, int]] = None,
        resize_hw: Optional[Tuple[int, int]] = None,
        crop_to_multiple: bool = False,
        size_multiple: int = 32,
        mask_threshold: float = 10.0 / 255.0,
    ) -> None:
        check_choice(layout, "layout", _LAYOUTS)
        check_positive_int(num_views, "num_views")
        check_positive_int(size_multiple, "size_multiple")
        if num_depth is not None:
            check_positive_int(num_depth, "num_depth")
        if not interval_scale > 0:
            raise ValueError(f"`interval_scale` must be > 0, got {interval_scale!r}")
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
        self.interval_scale = float(interval_scale)
        self.intrinsics_scale = float(
            intrinsics_scale if intrinsics_scale is not None else (4.0 if layout == "dtu_train" else 1.0)
        )
        self.stage_scales = tuple(float(s) for s in stage_scales)
        self.max_hw = None if max_hw is None else (int(max_hw[0]), int(max_hw[1]))
        self.resize_hw = None if resize_hw is None else (int(resize_hw[0]), int(resize_hw[1]))
        self.crop_to_multiple = bool(crop_to_multiple)
        self.size_multiple = size_multiple
        self.mask_threshold = float(mask_threshold)
        self.lights = self._check_lights(lights) if layout == "dtu_train" else (0,)
        self.scans = self._resolve_scans(scans)
        self._samples = self._build_samples()

    # ----------------------------------------------------------------- construction
    @staticmethod
    def _check_lights(lights: Sequence[int]) -> Tuple[int, ...]:
        lights = tuple(lights)
        if not lights:
            raise ValueError("`lights` must name at least one DTU light index in [0, 7)")
        for light in lights:
            if isinstance(light, bool) or not isinstance(light, (int, np.integer)) or not 0 <= light < _DTU_LIGHTS:
                raise ValueError(f"`lights`: light index {light!r} is out of range [0, {_DTU_LIGHTS})")
        return tuple(int(light) for light in lights)

    def _resolve_scans(self, scans: ScanSpec) -> List[str]:
        if scans is None:
            if self.layout == "dtu_train":
                found = [p.name[: -len("_train")] for p in (self.root / "Rectified").glob("*_train") if p.is_dir()]
            else:
                found = [p.name for p in self.root.iterdir() if (p / "pair.txt").is_file()]
            if not found:
                raise ValueError(f"no scans found under {self.root} for layout {self.layout!r}; pass `scans`")
            return sorted(found)
        if isinstance(scans, (str, Path)):
            path = Path(scans)
            if not path.is_file():
                raise FileNotFoundError(f"scan list file {path} does not exist (pass a list of names for scans)")
            with open(path, encoding="utf-8") as handle:
                names = [line.split("#", 1)[0].strip() for line in handle]
            names = [name for name in names if name]
            if not names:
                raise ValueError(f"scan list file {path} names no scans")
            return names
        names = [str(name) for name in scans]
        if not names:
            raise ValueError("`scans` is empty")
        return names

    def _build_samples(self) -> List[_Sample]:
        samples = []
        for scan in self.scans:
            pair_file = dtu_pair_file(self.root) if self.layout == "dtu_train" else eval_pair_file(self.root, scan)
            for entry in read_pair(pair_file):
                if len(entry.sources) < self.num_views - 1:
                    raise ValueError(
                        f"{pair_file}: reference view {entry.ref_view} of scan {scan!r} has "
                        f"{len(entry.sources)} source views but num_views={self.num_views} needs "
                        f"{self.num_views - 1}; lower `num_views`"
                    )
                src_views = tuple(entry.src_views[: self.num_views - 1])
                samples.extend(_Sample(scan, entry.ref_view, src_views, light) for light in self.lights)
        return samples

    # ----------------------------------------------------------------- access
    def __len__(self) -> int:
        return len(self._samples)

    def _view_files(self, sample: _Sample, view: int) -> ViewFiles:
        if self.layout == "dtu_train":
            return dtu_view_files(self.root, sample.scan, view, sample.light)
        return eval_view_files(self.root, sample.scan, view)

    def __getitem__(self, index: int) -> Dict[str, Any]:
        if not -len(self) <= index < len(self):
            raise IndexError(f"sample index {index} is out of range [0, {len(self)})")
        sample = self._samples[index]
        view_ids = (sample.ref_view, *sample.src_views)
        images, intrinsics, extrinsics = [], [], []
        ref_cam: Optional[CamFile] = None
        ref_fit: Optional[_Fit] = None
        for position, view in enumerate(view_ids):
            files = self._view_files(sample, view)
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
        proj = cameras_to_casmvsnet(cameras, self.stage_scales, mode="stride")
        item: Dict[str, Any] = {
            "imgs": torch.stack(images),
            "proj_matrices": {key: value[0] for key, value in proj.items()},
            "depth_values": self._depth_values(ref_cam, ref_files),
            "scan": sample.scan,
            "ref_view": int(sample.ref_view),
            "view_ids": torch.tensor(view_ids, dtype=torch.int64),
        }
        if ref_files.depth is not None:
            item["depth"], item["mask"] = self._ground_truth(ref_files, ref_fit)
        return item

    # ----------------------------------------------------------------- per view
    def _load_view(self, files: ViewFiles, scan: str, view: int) -> Tuple[torch.Tensor, CamFile, _Fit, torch.Tensor]:
        image = read_image(files.image)
        cam = read_cam(files.cam)
        fit = self._plan(image.shape[:2], f"{files.image} (scan {scan!r}, view {view})")
        K = scale_intrinsics(torch.from_numpy(cam.intrinsic), self.intrinsics_scale, mode="stride")
        tensor = torch.from_numpy(image).permute(2, 0, 1)
        if fit.resized_hw != fit.in_hw:
            tensor = F.interpolate(
                tensor[None], size=fit.resized_hw, mode="bilinear", align_corners=False, antialias=True
            )[0]
            tensor = tensor.clamp_(0.0, 1.0)
            scale = (fit.resized_hw[1] / fit.in_hw[1], fit.resized_hw[0] / fit.in_hw[0])
            K = scale_intrinsics(K, scale, mode="resize")
        tensor = tensor[:, fit.top : fit.top + fit.out_hw[0], fit.left : fit.left + fit.out_hw[1]]
        K = K.clone()
        K[0, 2] -= fit.left
        K[1, 2] -= fit.top
        return tensor.contiguous(), cam, fit, K.float()

    def _plan(self, in_hw: Tuple[int, int], what: str) -> _Fit:
        height, width = in_hw
        resized = (height, width) if self.resize_hw is None else self.resize_hw
        if self.max_hw is not None and (height > self.max_hw[0] or width > self.max_hw[1]):
            factor = min(self.max_hw[0] / height, self.max_hw[1] / width)
            resized = (max(1, math.floor(height * factor + 0.5)), max(1, math.floor(width * factor + 0.5)))
        out = resized
        m = self.size_multiple
        if self.crop_to_multiple:
            out = (resized[0] // m * m, resized[1] // m * m)
            if min(out) == 0:
                raise ValueError(f"{what}: image {resized[0]}x{resized[1]} is smaller than size_multiple={m}")
        if out[0] % m or out[1] % m:
            raise ValueError(
                f"{what}: image size {out[0]}x{out[1]} (H x W) is not a multiple of {m}; pass "
                f"crop_to_multiple=True, resize_hw, a max_hw whose result is a multiple of {m}, "
                "or another size_multiple"
            )
        for scale in self.stage_scales:
            if not (float(out[0] * scale).is_integer() and float(out[1] * scale).is_integer()):
                raise ValueError(f"{what}: image size {out[0]}x{out[1]} does not divide into stage scale {scale}")
        top, left = (resized[0] - out[0]) // 2, (resized[1] - out[1]) // 2
        return _Fit((height, width), resized, top, left, out)

    def _depth_values(self, cam: CamFile, files: ViewFiles) -> torch.Tensor:
        num_depth = self.num_depth if self.num_depth is not None else cam.depth_num
        if num_depth is None:
            raise ValueError(f"{files.cam}: no depth_num on the depth line and num_depth=None; pass num_depth")
        return make_depth_values(cam.depth_min, cam.depth_interval, num_depth, self.interval_scale)

    def _ground_truth(self, files: ViewFiles, fit: _Fit) -> Tuple[Dict[str, torch.Tensor], Dict[str, torch.Tensor]]:
        depth = read_pfm(files.depth)
        if depth.ndim != 2:
            raise ValueError(f"{files.depth}: expected a grey (Pf) depth map, got shape {depth.shape}")
        if files.mask is not None:
            mask = read_mask(files.mask, self.mask_threshold)
            if mask.shape != depth.shape:
                raise ValueError(f"{files.mask}: mask is {mask.shape} but depth {files.depth} is {depth.shape}")
        else:
            mask = depth > 0
        depth = self._fit_map(depth, fit, files.depth)
        mask = self._fit_map(mask, fit, files.depth)
        depths, masks = {}, {}
        for index, scale in enumerate(self.stage_scales):
            key = f"stage{index + 1}"
            hw = (round(fit.out_hw[0] * scale), round(fit.out_hw[1] * scale))
            depths[key] = torch.from_numpy(np.ascontiguousarray(stride_sample(depth, hw), dtype=np.float32))
            masks[key] = torch.from_numpy(np.ascontiguousarray(stride_sample(mask, hw), dtype=np.float32))
        return depths, masks

    @staticmethod
    def _fit_map(array: np.ndarray, fit: _Fit, path: Path) -> np.ndarray:
        """Bring a ground-truth map to the image grid, then apply the image's resize and crop."""
        if array.shape != fit.in_hw:
            ratio_h, ratio_w = fit.in_hw[0] / array.shape[0], fit.in_hw[1] / array.shape[1]
            if abs(ratio_h - ratio_w) > 1e-9:
                raise ValueError(
                    f"{path}: ground truth {array.shape} and image {fit.in_hw} differ by unequal factors "
                    f"({ratio_h:g} vs {ratio_w:g})"
                )
            array = stride_sample(array, fit.in_hw)
        if fit.resized_hw != fit.in_hw:
            rows = _nearest_index(fit.in_hw[0], fit.resized_hw[0], half_pixel=True)
            cols = _nearest_index(fit.in_hw[1], fit.resized_hw[1], half_pixel=True)
            array = array[rows][:, cols]
        return array[fit.top : fit.top + fit.out_hw[0], fit.left : fit.left + fit.out_hw[1]]
