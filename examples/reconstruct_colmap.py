"""From a COLMAP model to a fused point cloud, scored against the exact surface.

An analytic synthetic scene is written as a COLMAP workspace (``images/`` and a TEXT model in
``sparse/``: PINHOLE cameras, poses as quaternions, sparse points with their tracks, COLMAP's +0.5 pixel
centres), exactly what ``colmap image_undistorter`` leaves behind. The library's reconstruction pipeline
(:func:`mvsblocks.apps.reconstruct.reconstruct`, the API behind ``mvsblocks reconstruct``) then estimates a
depth map per view, with the shipped DDRNet weights (``--method network``) or the classical plane sweep
(``--method plane-sweep``), and fuses them into ``fused.ply``. The cloud is scored with the DTU protocol
(:func:`mvsblocks.metrics.dtu_metrics`) against the exact ground-truth surface points, in scene units (mm).

    python examples/reconstruct_colmap.py --out /tmp/colmap_demo
    python examples/reconstruct_colmap.py --out /tmp/colmap_demo --force --method plane-sweep --views 6

Output layout: ``{out}/colmap/{images,sparse}`` (the generated workspace) and ``{out}/reconstruction``
(depth maps, previews and ``fused.ply``).
"""

from __future__ import annotations

import argparse
import logging
import shutil
from pathlib import Path

import numpy as np
import torch

from mvsblocks.apps.reconstruct import ReconstructConfig, reconstruct
from mvsblocks.apps.reconstruct.config import METHODS, NETWORK
from mvsblocks.apps.report import orbit_extrinsics, render_points
from mvsblocks.fusion import FusionConfig
from mvsblocks.geometry import depth_to_points, project_points
from mvsblocks.io import (
    ColmapModel,
    ColmapPoint3D,
    colmap_model_from_cameras,
    read_ply,
    write_colmap_text,
    write_image,
)
from mvsblocks.metrics import dtu_metrics
from mvsblocks.synthetic import SyntheticSample, make_sample, render_depth

#: COLMAP puts the centre of the top-left pixel at (0.5, 0.5), the library at (0, 0) (keypoints shift by it)
COLMAP_OFFSET = 0.5


def sparse_points(sample: SyntheticSample, depth: torch.Tensor, step: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Sparse 3D points and their visibility, as a structure-from-motion run would give them.

    Every ``step``-th pixel of every view is back-projected at its exact depth; a point is seen by a view
    when it projects inside the image, in front of it, where that view's own depth agrees within 0.5 %.

    Returns:
        ``xyz (P, 3)`` world points and ``visible (V, P)`` bool.
    """
    V, H, W = depth.shape
    world = depth_to_points(depth, sample.intrinsics, sample.extrinsics)  # (V, H, W, 3)
    grid = world[:, step // 2 :: step, step // 2 :: step]
    hit = depth[:, step // 2 :: step, step // 2 :: step] > 0
    xyz = grid[hit]  # (P, 3)
    uv, z = project_points(xyz.expand(V, -1, -1), sample.intrinsics, sample.extrinsics)  # (V, P, 2), (V, P)
    u, v = uv[..., 0].round().long(), uv[..., 1].round().long()
    inside = (z > 0) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
    seen_depth = depth[torch.arange(V)[:, None], v.clamp(0, H - 1), u.clamp(0, W - 1)]
    visible = inside & ((seen_depth - z).abs() < 5e-3 * z)
    return xyz, visible


def colmap_model(sample: SyntheticSample, xyz: torch.Tensor, visible: torch.Tensor) -> ColmapModel:
    """The sparse model: one PINHOLE camera per view, poses, keypoints and tracks."""
    V, _, H, W = sample.images.shape
    K, E = sample.intrinsics.double().numpy(), sample.extrinsics.double().numpy()
    posed = colmap_model_from_cameras(K, E, W, H, [image_name(view) for view in range(V)])
    uv, _ = project_points(xyz.expand(V, -1, -1), sample.intrinsics, sample.extrinsics)
    images, tracks = {}, [[] for _ in range(xyz.shape[0])]
    for view in range(V):
        seen = torch.nonzero(visible[view]).squeeze(1)
        for index, point in enumerate(seen.tolist()):
            tracks[point].append((view + 1, index))
        keypoints = (uv[view, seen].double() + COLMAP_OFFSET).numpy()
        images[view + 1] = posed.images[view + 1]._replace(
            xys=keypoints, point3d_ids=(seen + 1).numpy().astype(np.int64)
        )
    points = {}
    for point, track in enumerate(tracks):
        if track:
            image_ids, indices = (np.array(column, dtype=np.int64) for column in zip(*track))
            rgb = np.array([128, 128, 128], dtype=np.uint8)
            points[point + 1] = ColmapPoint3D(point + 1, xyz[point].double().numpy(), rgb, 0.5, image_ids, indices)
    return ColmapModel(posed.cameras, images, points)


def image_name(view: int) -> str:
    return f"view{view:02d}.png"


def write_workspace(sample: SyntheticSample, root: Path, step: int) -> Path:
    """``root/images/*.png`` and the TEXT model ``root/sparse/{cameras,images,points3D}.txt``."""
    depth, _ = render_depth(sample.scene, sample.intrinsics, sample.extrinsics, *sample.images.shape[-2:])
    xyz, visible = sparse_points(sample, depth, step)
    for view, image in enumerate(sample.images):
        write_image(root / "images" / image_name(view), image.permute(1, 2, 0))
    model = colmap_model(sample, xyz, visible)
    write_colmap_text(root / "sparse", model)
    print(f"COLMAP workspace {root}: {len(model.images)} images, {len(model.points3d)} sparse points")
    return root


def write_preview(cloud, sample: SyntheticSample, path: Path, overwrite: bool, degrees: float = 25.0) -> Path:
    """A PNG of the fused cloud seen from the reference camera orbited ``degrees`` about the cloud's centre."""
    height, width = sample.images.shape[-2:]
    scale = 2  # render at twice the image size
    K = sample.intrinsics[0].double().numpy().copy()
    K[:2] *= scale
    K[0, 0] *= 0.7  # a wider view than the camera's, so the turned cloud stays in the frame
    K[1, 1] *= 0.7
    centre = cloud.points.double().median(dim=0).values.numpy()
    E = orbit_extrinsics(sample.extrinsics[0].double().numpy(), centre, degrees)
    image = render_points(cloud.points, cloud.colors, K, E, height * scale, width * scale, radius=1)
    write_image(path, image, overwrite=overwrite)
    return path


def prepare_out(out: Path, force: bool) -> tuple[Path, Path]:
    """``(workspace, reconstruction)`` folders under ``out``; a non-empty ``out`` needs ``force``."""
    if out.exists() and (not out.is_dir() or any(out.iterdir())) and not force:
        raise SystemExit(f"{out} exists and is not an empty folder; pass --force to replace this example's outputs")
    workspace = out / "colmap"
    if workspace.exists():
        shutil.rmtree(workspace)  # only the workspace this example writes; reconstruct's force handles the rest
    return workspace, out / "reconstruction"


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder (must be empty unless --force)")
    parser.add_argument("--force", action="store_true", help="replace the outputs of an earlier run in --out")
    parser.add_argument("--height", type=int, default=128, help="image height, a multiple of 32")
    parser.add_argument("--width", type=int, default=160, help="image width, a multiple of 32")
    parser.add_argument("--views", type=int, default=5, help="views of the scene (each gets a depth map)")
    parser.add_argument("--max-size", type=int, default=None, help="longest side fed to the estimator")
    parser.add_argument("--method", choices=METHODS, default=NETWORK, help="network: shipped DDRNet weights")
    parser.add_argument("--min-views", type=int, default=2, help="consistent source views a fused point needs")
    parser.add_argument("--sparse-step", type=int, default=8, help="pixel step of the sparse points")
    parser.add_argument("--seed", type=int, default=0, help="scene seed")
    parser.add_argument("--device", default=None, help="torch device (default: cuda if available, else cpu)")
    return parser.parse_args()


def main() -> None:
    logging.basicConfig(level=logging.WARNING)
    args = parse_args()
    workspace, recon_dir = prepare_out(args.out, args.force)
    sample = make_sample(args.seed, num_views=args.views, height=args.height, width=args.width, num_depth=192)
    write_workspace(sample, workspace, args.sparse_step)
    config = ReconstructConfig(
        method=args.method,
        max_size=args.max_size or max(args.height, args.width),
        num_views=min(args.views, 5),
        fusion=FusionConfig(min_views=min(args.min_views, args.views - 1)),
        force=args.force,
        device=args.device,
    )
    result = reconstruct(workspace, recon_dir, config)
    cloud = read_ply(result.ply)
    print(f"{args.method}: {len(result.depth_paths)} depth maps, {result.num_points} fused points in {result.ply}")
    scores = dtu_metrics(cloud.points, sample.points, density=0.2, max_distance=20.0)
    print(f"accuracy {scores.accuracy:.3f}  completeness {scores.completeness:.3f}  overall {scores.overall:.3f} "
          f"(mm; {scores.pred_inliers}/{scores.num_pred} fused and {scores.gt_inliers}/{scores.num_gt} "
          "ground-truth points within 20 mm)")  # fmt: skip
    if cloud.points.shape[0]:
        print(f"preview of the cloud: {write_preview(cloud, sample, args.out / 'cloud_preview.png', args.force)}")


if __name__ == "__main__":
    main()
