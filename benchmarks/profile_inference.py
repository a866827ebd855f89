"""Where DDRNet inference spends its time: the operator profile of one forward on the default (fast) kernels.

    python benchmarks/profile_inference.py                        # 1184x1600 V=5, the official configuration
    python benchmarks/profile_inference.py --size 512 640 --views 3 --rows 15

Prints the wall time of the profiled forward and the operators by self CPU time (share, calls). The
one-pass warp (:mod:`mvsblocks.cost.native`) shows as ``native warp+variance`` (a ``record_function``
range: its C++ threads are outside the profiler's view, so its self time is its wall time).
"""

from __future__ import annotations

import argparse
import time

import torch
from torch.profiler import ProfilerActivity, profile

from mvsblocks.geometry import Cameras
from mvsblocks.models import DDRNet, DDRNetConfig
from mvsblocks.synthetic import make_sample


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, nargs=2, default=(1184, 1600), metavar=("H", "W"))
    parser.add_argument("--views", type=int, default=5)
    parser.add_argument("--rows", type=int, default=12)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    sample = make_sample(args.seed, num_views=args.views, height=args.size[0], width=args.size[1], with_points=False)
    imgs = sample.images[None].float()
    cams = Cameras(sample.intrinsics[None].float(), sample.extrinsics[None].float())
    depth_values = sample.depth_values[None].float()
    model = DDRNet(DDRNetConfig.official_ddrnet()).eval()
    with torch.inference_mode():
        model(imgs, cams, depth_values)  # warm-up (and the kernel's first build)
        with profile(activities=[ProfilerActivity.CPU]) as prof:
            start = time.perf_counter()
            model(imgs, cams, depth_values)
            wall = time.perf_counter() - start
    events = [e for e in prof.key_averages() if e.self_cpu_time_total > 0]
    total = sum(e.self_cpu_time_total for e in events)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; {args.size[0]}x{args.size[1]} V={args.views}")
    print(f"one forward: {wall:.2f} s wall (profiled)\n")
    print(f"{'operator':44s} {'self time':>10s} {'share':>7s} {'calls':>6s}")
    for event in sorted(events, key=lambda e: -e.self_cpu_time_total)[: args.rows]:
        share = event.self_cpu_time_total / total
        print(f"{event.key[:44]:44s} {event.self_cpu_time_total / 1e6:8.2f} s {share:6.1%} {event.count:6d}")


if __name__ == "__main__":
    main()
