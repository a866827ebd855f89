"""Time and peak memory of ``downsample_points`` (the DTU thinning): bounded ball queries against all pairs.

The old implementation queried the KD-tree for every candidate of a 65,536-point block at once, so a
dense cluster (every pair closer than ``density``) held all ``N²`` neighbour indices as Python lists:
3.1 GB for 8,000 points in a 1e-3 cube at density 0.2. The current one counts neighbours first and
fetches the neighbour lists of the surviving candidates in groups of a bounded number of pairs. Both
run here on the same points, and their results are compared (they must be identical). Clouds:

- ``dense``: N points uniform in a 1e-3 cube, density 0.2 (one point survives; the worst case);
- ``surface``: N points on a sphere of radius 50 mm with 0.05 mm noise, density 0.2 (a DTU-like
  prediction: a few neighbours per point, most points thinned away at 1e6).

    python benchmarks/downsample_points.py              # old up to 4,000 dense points, new up to 100,000
    python benchmarks/downsample_points.py --old-max 8000 --small
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from _common import configure_malloc, median_time, mib, peak_memory

import mvsblocks.metrics.pointcloud as pointcloud
from mvsblocks.metrics import downsample_points
from mvsblocks.metrics.nearest import require_scipy


def old_greedy_keep(points: np.ndarray, density: float, block: int = 65536) -> np.ndarray:
    """The previous ``_greedy_keep``: every candidate of a block queried at once (all pairs in a cluster)."""
    tree = require_scipy().cKDTree(points)
    radius = float(np.nextafter(density, 0.0))
    removed = np.zeros(points.shape[0], dtype=bool)
    keep = np.zeros(points.shape[0], dtype=bool)
    for start in range(0, points.shape[0], block):
        candidates = start + np.flatnonzero(~removed[start : start + block])
        neighbours = tree.query_ball_point(points[candidates], r=radius, workers=-1, return_sorted=False)
        for index, near in zip(candidates.tolist(), neighbours):
            if not removed[index]:
                keep[index] = True
                removed[near] = True
    return keep


def old_downsample(points: torch.Tensor, density: float) -> torch.Tensor:
    """``downsample_points`` with the previous ``_greedy_keep`` (the same wrapper around it)."""
    current = pointcloud._greedy_keep
    pointcloud._greedy_keep = old_greedy_keep
    try:
        return downsample_points(points, density)
    finally:
        pointcloud._greedy_keep = current


def make_cloud(n: int, kind: str, seed: int = 0) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    if kind == "dense":
        return torch.rand(n, 3, generator=generator, dtype=torch.float64) * 1e-3
    directions = torch.randn(n, 3, generator=generator, dtype=torch.float64)
    directions /= directions.norm(dim=1, keepdim=True)
    return directions * (50.0 + 0.05 * torch.randn(n, 1, generator=generator, dtype=torch.float64))


def measure(fn, repeats: int) -> tuple[float, int, torch.Tensor]:
    """(median seconds, peak bytes, the result) of ``fn``."""
    peak, result = peak_memory(fn)
    seconds = median_time(fn, repeats)
    return seconds, peak, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--small", action="store_true", help="small sizes for a smoke run")
    parser.add_argument("--old-max", type=int, default=4000, help="largest dense cloud given to the old code")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--density", type=float, default=0.2)
    args = parser.parse_args()
    configure_malloc()
    dense = [1000, 2000, 4000] if args.small else [2000, 4000, 8000, 16000, 100000]
    surface = [10**5] if args.small else [10**5, 10**6]
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, density {args.density:g}, "
        f"medians of {args.repeats}; peak: resident-set growth during one call"
    )
    print("cloud      points     new time / peak           old time / peak           kept  same")
    for kind, sizes in (("dense", dense), ("surface", surface)):
        for n in sizes:
            points = make_cloud(n, kind)
            downsample_points(points[:100], args.density)  # warm-up (imports, thread pools)
            new_s, new_peak, kept = measure(lambda: downsample_points(points, args.density), args.repeats)
            row = f"{kind:8s} {n:8d}  {new_s:8.3f} s {mib(new_peak)}"
            if kind == "surface" or n <= args.old_max:
                old_s, old_peak, old_kept = measure(lambda: old_downsample(points, args.density), args.repeats)
                row += f"   {old_s:8.3f} s {mib(old_peak)}  {kept.shape[0]:7d}  {torch.equal(kept, old_kept)}"
            else:
                row += f"   {'(not run: all pairs do not fit)':27s}  {kept.shape[0]:7d}"
            print(row, flush=True)
            time.sleep(0.1)


if __name__ == "__main__":
    main()
