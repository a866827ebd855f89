"""The user's path on scenes with exact geometry: photos → SfM (pycolmap) → ``reconstruct`` → scores.

A held-out realistic synthetic scene (:func:`~mvsblocks.synthetic.make_realistic_sample`, held-out
textures) is written as bare photos. Two reconstructions are scored against its exact geometry:

- ``sfm``: what a user gets: :func:`mvsblocks.apps.reconstruct.reconstruct` on the photo folder with its
  default options (SfM through pycolmap, the depth range from the sparse points, default fusion);
- ``true``: the same images with their true cameras and a depth range 5 % around each view's true depth
  (an evaluation-layout scan), so the difference between the two is what SfM and the range cost.

The SfM model is aligned to the truth by the similarity fitted to the camera centres and axes
(:func:`~mvsblocks.apps.reconstruct.alignment.fit_camera_similarity`); its depth maps are scaled by ``s`` and
compared with the exact depth ray-cast through the aligned cameras at the depth map's own grid, so
downscaling and cropping are scored exactly. ``bad@τ`` is the share of valid pixels whose error exceeds
``τ``, one pixel of reprojection in the best other view of the scene
(:func:`~mvsblocks.metrics.reprojection_tolerance`); the cloud is scored with the DTU protocol in the
scene's units (mm).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch

from mvsblocks.apps.reconstruct import ReconstructConfig, reconstruct
from mvsblocks.apps.reconstruct.alignment import Similarity, align_extrinsics, fit_camera_similarity
from mvsblocks.io import read_cam, read_pfm, read_ply, write_eval_layout
from mvsblocks.metrics import dtu_metrics, reprojection_tolerance, tolerance_errors
from mvsblocks.synthetic import make_realistic_sample, render_depth
from mvsblocks.synthetic.realism import Realism
from mvsblocks.synthetic.sample import SyntheticSample

__all__ = ["PHOTO_REALISM", "make_photo_scene", "run_check", "score_reconstruction", "write_photos", "write_true_scan"]


#: Scenes SfM can register: the held-out orbit rig beside arcs and lines, few texture-less surfaces, no
#: dark or noisy captures (SIFT finds too few features there at these sizes); every other knob is the default.
PHOTO_REALISM = Realism(rigs=("arc", "orbit"), angle=(12.0, 30.0), textureless=0.05, low_light=0.0, noisy=0.0)


def make_photo_scene(seed: int, num_views: int, height: int, width: int) -> SyntheticSample:
    """A held-out realistic scene with its dense surface points (deterministic in ``seed``)."""
    return make_realistic_sample(
        seed, num_views=num_views, height=height, width=width, num_depth=192, split="heldout",
        realism=PHOTO_REALISM, with_points=True,
    )  # fmt: skip


def photo_name(view: int) -> str:
    """The file name of view ``view`` in the photo folder."""
    return f"photo{view:03d}.jpg"


#: The diagonal of a 35 mm film frame (36 × 24 mm), which EXIF's 35 mm-equivalent focal length refers to.
FILM_DIAGONAL_MM = math.hypot(36.0, 24.0)


def exif_focal_35mm(focal: float, height: int, width: int) -> int:
    """The EXIF ``FocalLengthIn35mmFilm`` (whole mm) of a focal length in pixels: same field of view on the diagonal.

    Example:
        >>> exif_focal_35mm(480.0, 288, 384)   # a 480-pixel diagonal seen as a 43.3 mm one
        43
    """
    return max(1, round(focal * FILM_DIAGONAL_MM / math.hypot(height, width)))


def write_photos(sample: SyntheticSample, folder: Path, quality: int = 95) -> Path:
    """The images of ``sample`` as JPEG photos in ``folder``, as a camera writes them (no poses: SfM finds them).

    Each file carries what a camera's EXIF tells COLMAP: the 35 mm-equivalent focal length (whole mm, so
    the prior is off by up to half a millimetre; bundle adjustment refines it) and a make and model.
    """
    from PIL import Image  # the [cli] extra

    folder.mkdir(parents=True, exist_ok=True)
    height, width = sample.images.shape[-2:]
    for view, image in enumerate(sample.images):
        exif = Image.Exif()
        exif[0x010F], exif[0x0110] = "mvsblocks", "synthetic"  # Make, Model
        exif.get_ifd(0x8769)[0xA405] = exif_focal_35mm(float(sample.intrinsics[view, 0, 0]), height, width)
        pixels = (image.permute(1, 2, 0).clamp(0, 1) * 255).round().to(torch.uint8).numpy()
        Image.fromarray(pixels).save(folder / photo_name(view), quality=quality, exif=exif.tobytes())
    return folder


def _true_depths(sample: SyntheticSample) -> torch.Tensor:
    height, width = sample.images.shape[-2:]
    depth, _ = render_depth(sample.scene, sample.intrinsics, sample.extrinsics, height, width)
    return depth


def write_true_scan(sample: SyntheticSample, root: Path, margin: float = 0.05) -> Path:
    """An evaluation-layout scan with the true cameras and a range ``margin`` around each view's depth."""
    depth = _true_depths(sample).double()
    lo = torch.stack([d[d > 0].min() for d in depth]) * (1 - margin)
    hi = torch.stack([d[d > 0].max() for d in depth]) * (1 + margin)
    return write_eval_layout(
        root, "true", sample.images, sample.intrinsics.double(), sample.extrinsics.double(),
        lo.numpy(), ((hi - lo) / 191).numpy(), 192, depth_max=hi.numpy(),
    )  # fmt: skip


def _view_names(out_dir: Path) -> dict[int, str]:
    path = out_dir / "image_names.txt"
    if not path.is_file():
        return {}
    rows = (line.split(maxsplit=1) for line in path.read_text(encoding="utf-8").splitlines() if line.strip())
    return {int(view): name for view, name in rows}


def _gt_index(out_dir: Path, views: list[int]) -> dict[int, int]:
    names = _view_names(out_dir)
    if not names:
        return {view: view for view in views}
    return {view: int(Path(names[view]).stem.removeprefix("photo")) for view in views}


def score_reconstruction(out_dir: Path, sample: SyntheticSample) -> dict[str, Any]:
    """``bad@τ``, ``bad@2τ``, relative MAE (pooled over views) and the DTU cloud scores of a reconstruction."""
    views = sorted(int(p.stem) for p in (out_dir / "depths").glob("*.pfm"))
    cams = {view: read_cam(out_dir / "cams" / f"{view:08d}_cam.txt") for view in views}
    index = _gt_index(out_dir, views)
    E_model = np.stack([cams[v].extrinsic for v in views])
    true_E = sample.extrinsics.double().numpy()[[index[v] for v in views]]
    fit = fit_camera_similarity(E_model, true_E) if len(views) > 1 else None
    if fit is None or fit.scale <= 0:
        fit = Similarity(1.0, np.eye(3), np.zeros(3), 0.0)
    E_aligned = torch.from_numpy(align_extrinsics(E_model, fit))
    preds, gts, tols = [], [], []
    for i, view in enumerate(views):
        pred = torch.from_numpy(np.ascontiguousarray(read_pfm(out_dir / "depths" / f"{view:08d}.pfm"))).double()
        h, w = pred.shape
        K = torch.from_numpy(np.stack([cams[v].intrinsic for v in views]))
        order = [i] + [j for j in range(len(views)) if j != i]
        gt, _ = render_depth(sample.scene, K[[i]].float(), E_aligned[[i]].float(), h, w)
        tol = reprojection_tolerance(gt[0].double(), K[order], E_aligned[order])
        preds.append(pred.flatten() * fit.scale)
        gts.append(gt[0].double().flatten())
        tols.append(tol.flatten())
    pred, gt, tol = torch.cat(preds), torch.cat(gts), torch.cat(tols)
    errors = tolerance_errors(pred, gt, gt > 0, tol)
    cloud = read_ply(out_dir / "fused.ply")
    points = torch.from_numpy(fit.apply(cloud.points.double().numpy())).float()
    dtu = dtu_metrics(points, sample.points, density=0.0, max_distance=20.0)
    return {
        "bad_1": errors.bad[0], "bad_2": errors.bad[1], "relative_mae": errors.relative_mae,
        "points": int(points.shape[0]), "accuracy": dtu.accuracy, "completeness": dtu.completeness,
        "overall": dtu.overall, "views": len(views), "scale": fit.scale, "centre_rms": fit.rms,
    }  # fmt: skip


def run_check(
    seed: int,
    root: Path,
    num_views: int = 8,
    height: int = 288,
    width: int = 384,
    config: Optional[ReconstructConfig] = None,
) -> dict[str, Any]:
    """Reconstruct one scene both ways (SfM and true cameras) under ``root`` and score both."""
    sample = make_photo_scene(seed, num_views, height, width)
    photos = write_photos(sample, root / "photos")
    config = ReconstructConfig() if config is None else config
    result: dict[str, Any] = {"seed": seed, "views": num_views, "height": height, "width": width}
    start = time.perf_counter()
    reconstruct(photos, root / "sfm", config)
    result["sfm_seconds"] = time.perf_counter() - start
    result["sfm"] = score_reconstruction(root / "sfm", sample)
    manifest = json.loads((root / "sfm" / "reconstruct.json").read_text(encoding="utf-8"))
    result["ranges"] = manifest.get("report", {}).get("ranges")
    start = time.perf_counter()
    reconstruct(write_true_scan(sample, root / "scans"), root / "true", config)
    result["true_seconds"] = time.perf_counter() - start
    result["true"] = score_reconstruction(root / "true", sample)
    return result
