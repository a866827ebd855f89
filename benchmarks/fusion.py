"""Time and peak memory of ``fuse_depth_maps`` (streamed) against a naive fusion that holds every map.

The scene: a plane through the target of a DTU-like cap of ``V`` cameras (5-30 degrees apart), its
exact depth per view (ray/plane intersection) times ``1 + N(0, 0.2 %)`` noise, a confidence uniform in
``[0.6, 1]`` and an image derived from the depth. Each view's source list is its 10 nearest cameras.
The streamed run reads the views from a lazy sequence that builds a view on access (as a loader
reading PFM files would); the naive reference, written after the official ``filter_depth``, first
materialises all ``V`` views, then for each reference runs the full-map check against every source
and keeps all 10 reprojected depth maps and masks before averaging. Both give the same cloud.

    python benchmarks/fusion.py            # 49 views at 1184 x 1600, 10 sources (several minutes on 2 cores)
    python benchmarks/fusion.py --small    # 16 views at 148 x 200

Peak memory is the resident set above the level before the call (it includes the output cloud,
``N x 15`` bytes, and its final concatenation); times are of that run (``--repeats N``: medians of N).
"""

from __future__ import annotations

import argparse
import time

import torch
from _common import configure_malloc, median_time, mib, peak_memory

from mvsblocks.fusion import FusionConfig, FusionView, fuse_depth_maps, geometric_consistency
from mvsblocks.geometry import depth_to_points
from mvsblocks.io import PointCloud
from mvsblocks.synthetic import dtu_like_rig

NOISE, SOURCES = 0.002, 10


class SyntheticViews:
    """A lazy sequence of noisy plane depth maps: view ``i`` is built (deterministically) when indexed."""

    def __init__(self, num_views: int, height: int, width: int) -> None:
        self.K, self.E = dtu_like_rig(num_views, height, width, min_angle=5.0, max_angle=30.0, seed=0)
        self.height, self.width = height, width

    def __len__(self) -> int:
        return self.K.shape[0]

    def __getitem__(self, index: int) -> FusionView:
        K, E = self.K[index], self.E[index]
        v, u = torch.meshgrid(
            torch.arange(self.height, dtype=torch.float32), torch.arange(self.width, dtype=torch.float32), indexing="ij"
        )
        rays = torch.linalg.inv(K).float() @ torch.stack([u, v, torch.ones_like(u)]).reshape(3, -1)
        normal = torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64)  # the plane z = 0 through the target
        centre = -(E[:3, :3].T @ E[:3, 3])
        world_normal_in_cam = (E[:3, :3] @ normal).float()
        depth = (float(normal @ centre) / -(world_normal_in_cam @ rays)).reshape(self.height, self.width)
        gen = torch.Generator().manual_seed(index)
        depth = depth * (1 + NOISE * torch.randn(depth.shape, generator=gen))
        confidence = 0.6 + 0.4 * torch.rand(depth.shape, generator=gen)
        image = torch.stack([depth / 1000 % 1, (u / self.width), (v / self.height)]).clamp(0, 1)
        return FusionView(depth, confidence, image, K.float(), E.float())

    def pairs(self) -> list[list[int]]:
        centres = torch.stack([-(E[:3, :3].T @ E[:3, 3]) for E in self.E])
        distance = torch.cdist(centres, centres)
        distance.fill_diagonal_(float("inf"))
        return distance.argsort(dim=1)[:, :SOURCES].tolist()


def naive_fuse(lazy: SyntheticViews, pairs: list[list[int]], config: FusionConfig) -> PointCloud:
    """The official memory pattern: all views in memory, all reprojected source maps kept per reference."""
    views = [lazy[i] for i in range(len(lazy))]
    parts = []
    for ref, sources in zip(views, pairs):
        outs = [
            geometric_consistency(
                ref.depth, ref.intrinsics, ref.extrinsics, views[j].depth, views[j].intrinsics, views[j].extrinsics,
                config.pixel_threshold, config.depth_threshold,
            )
            for j in sources
        ]  # fmt: skip
        count = torch.stack([o.mask for o in outs]).sum(0)
        average = (torch.stack([o.depth for o in outs]).sum(0) + ref.depth) / (count + 1)
        keep = (ref.depth > 0) & (ref.confidence > config.conf_threshold) & (count >= config.min_views)
        points = depth_to_points(average[None], ref.intrinsics[None], ref.extrinsics[None])[0][keep]
        colors = (ref.image.permute(1, 2, 0)[keep].clamp(0, 1) * 255).round().to(torch.uint8)
        parts.append((points, colors))
        del outs, count, average
    return PointCloud(torch.cat([p for p, _ in parts]), torch.cat([c for _, c in parts]))


def timed_peak(fn):
    """``(peak bytes, wall seconds, result)`` of one call."""
    start = time.perf_counter()
    peak, result = peak_memory(fn)
    return peak, time.perf_counter() - start, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--small", action="store_true", help="16 views at 148 x 200 for a smoke run")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    V, H, W = (16, 148, 200) if args.small else (49, 1184, 1600)
    lazy = SyntheticViews(V, H, W)
    pairs, config = lazy.pairs(), FusionConfig()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, CPU, V={V}, {H}x{W}, {SOURCES} sources")
    start = time.perf_counter()
    lazy[0]
    print(f"building one view: {time.perf_counter() - start:.3f} s (included in both timings)")
    configure_malloc()
    lean_peak, lean_time, lean = timed_peak(lambda: fuse_depth_maps(lazy, pairs, config))
    print(f"streamed (first run): {mib(lean_peak)}, {lean_time:.2f} s, {lean.points.shape[0]} points", flush=True)
    naive_peak, naive_time, naive = timed_peak(lambda: naive_fuse(lazy, pairs, config))
    same = lean.points.shape == naive.points.shape and bool(lean.colors.equal(naive.colors))
    diff = float((lean.points - naive.points).abs().max()) if same and len(lean.points) else float("nan")
    del naive
    if args.repeats > 1:  # further runs for the median (the first, measured run counts once)
        lean_time = median_time(lambda: fuse_depth_maps(lazy, pairs, config), args.repeats)
        naive_time = median_time(lambda: naive_fuse(lazy, pairs, config), args.repeats)
    print(f"points: {lean.points.shape[0]} ({lean.points.shape[0] / (V * H * W):.1%} of all pixels), "
          f"cloud {mib(lean.points.shape[0] * 15)}; same as naive: {same}, max |diff| {diff:.2e}")  # fmt: skip
    print("\n             peak memory     time")
    print(f"naive     {mib(naive_peak)}  {naive_time:7.2f} s")
    print(f"streamed  {mib(lean_peak)}  {lean_time:7.2f} s")
    print(f"ratio     {lean_peak / naive_peak:12.3f}x  {lean_time / naive_time:7.3f}x")


if __name__ == "__main__":
    main()
