"""Seconds per view of ``reconstruct`` with its defaults, on a COLMAP workspace whose views are open.

The workspace is the held-out photo-like scene of :mod:`mvsblocks.apps.panel.sfm_check`, written as a COLMAP
TEXT model from its true cameras with sparse points on a coarse pixel grid of the nearer half of each
view's depths only (the far half has none, as after a narrow-baseline SfM run), so every view is probed.
Run it against another checkout with ``PYTHONPATH=OTHER/src`` to compare versions on the same machine;
it prints the median of ``--repeats`` runs.

    python benchmarks/reconstruct_time.py --views 5 --repeats 3
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from mvsblocks.apps.reconstruct import reconstruct
from mvsblocks.geometry import depth_to_points, project_points
from mvsblocks.io import ColmapModel, ColmapPoint3D, colmap_model_from_cameras, write_colmap_text, write_image
from mvsblocks.synthetic import make_realistic_sample, render_depth


def workspace(root: Path, views: int, height: int, width: int) -> Path:
    sample = make_realistic_sample(7, num_views=views, height=height, width=width, split="heldout")
    depth, _ = render_depth(sample.scene, sample.intrinsics, sample.extrinsics, height, width)
    world = depth_to_points(depth, sample.intrinsics, sample.extrinsics)[:, 4::8, 4::8]
    z = depth[:, 4::8, 4::8]
    near = (z > 0) & (z < torch.quantile(z[z > 0], 0.5))
    xyz = world[near]
    uv, zz = project_points(xyz.expand(views, -1, -1), sample.intrinsics, sample.extrinsics)
    u, v = uv[..., 0].round().long(), uv[..., 1].round().long()
    inside = (zz > 0) & (u >= 0) & (u < width) & (v >= 0) & (v < height)
    seen = depth[torch.arange(views)[:, None], v.clamp(0, height - 1), u.clamp(0, width - 1)]
    visible = inside & ((seen - zz).abs() < 5e-3 * zz)
    names = [f"view{i:02d}.png" for i in range(views)]
    posed = colmap_model_from_cameras(sample.intrinsics.double().numpy(), sample.extrinsics.double().numpy(),
                                      width, height, names)  # fmt: skip
    images, tracks = {}, [[] for _ in range(xyz.shape[0])]
    for i in range(views):
        ids = torch.nonzero(visible[i]).squeeze(1)
        for k, p in enumerate(ids.tolist()):
            tracks[p].append((i + 1, k))
        images[i + 1] = posed.images[i + 1]._replace(xys=(uv[i, ids].double() + 0.5).numpy(),
                                                     point3d_ids=(ids + 1).numpy().astype(np.int64))  # fmt: skip
        write_image(root / "images" / names[i], sample.images[i].permute(1, 2, 0))
    points = {p + 1: ColmapPoint3D(p + 1, xyz[p].double().numpy(), np.array([128, 128, 128], np.uint8), 0.5,
                                   np.array([a for a, _ in t], np.int64), np.array([b for _, b in t], np.int64))
              for p, t in enumerate(tracks) if t}  # fmt: skip
    write_colmap_text(root / "sparse", ColmapModel(posed.cameras, images, points))
    return root


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=int, default=5)
    parser.add_argument("--height", type=int, default=288)
    parser.add_argument("--width", type=int, default=384)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    times = []
    with tempfile.TemporaryDirectory() as folder:
        ws = workspace(Path(folder) / "ws", args.views, args.height, args.width)
        for repeat in range(args.repeats):
            start = time.perf_counter()
            reconstruct(ws, Path(folder) / f"out{repeat}")
            times.append((time.perf_counter() - start) / args.views)
    runs = ", ".join(f"{t:.2f}" for t in times)
    print(f"reconstruct, {args.views} views {args.height}x{args.width}: "
          f"median {statistics.median(times):.2f} s per view (runs: {runs})")  # fmt: skip


if __name__ == "__main__":
    main()
