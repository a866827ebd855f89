"""The roofline of DDRNet inference: each phase's achieved rate against this machine's GEMM and copy rates.

    python benchmarks/roofline.py                                  # 1184x1600 V=5, official configuration
    python benchmarks/roofline.py --size 512 640 --views 3 --json benchmarks/results/roofline_512x640.json

One forward on the default (fast) kernels runs under the profiler, each stage in its own range. Per stage
and phase it reports the time and:

- oneDNN convolutions (regular and transposed, 2D and 3D): GFLOP/s from every call's shapes, and the
  fraction of the single-precision GEMM rate (``benchmarks/machine_rates.py``);
- the one-pass warp + variance (:mod:`mvsblocks.cost.native`): GB/s of its compulsory traffic (the volume
  written once, every feature map read once) against the copy rate, and bilinear samples per second
  (one sample: one channel of one source view at one hypothesis of one pixel, from four corners);
- layout copies (``aten::copy_``): GB/s read + written, against the copy rate.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections import defaultdict
from pathlib import Path

import torch
from machine_rates import machine_rates
from torch.profiler import ProfilerActivity, profile, record_function

from mvsblocks.geometry import Cameras
from mvsblocks.models import DDRNet, DDRNetConfig
from mvsblocks.synthetic import make_sample


def conv_flops(event) -> float:
    """2 x the multiply-adds of one oneDNN convolution call, from its recorded shapes and arguments."""
    x, weight = event.input_shapes[0], event.input_shapes[1]
    if "transpose" in event.name:  # every input element meets every weight of its group once
        return 2.0 * math.prod(x) * math.prod(weight[1:])
    padding, stride = event.concrete_inputs[3], event.concrete_inputs[4]  # (x, w, b, padding, stride, ...)
    spatial = [(size + 2 * p - k) // s + 1 for size, p, k, s in zip(x[2:], padding, weight[2:], stride)]
    return 2.0 * x[0] * weight[0] * math.prod(spatial) * math.prod(weight[1:])


def profile_forward(size, views, seed):
    """One profiled forward: ``(profiler, wall seconds, {stage: (B, V, C, D, H, W)})``."""
    torch.manual_seed(seed)
    sample = make_sample(seed, num_views=views, height=size[0], width=size[1], with_points=False)
    imgs, depth_values = sample.images[None].float(), sample.depth_values[None].float()
    cams = Cameras(sample.intrinsics[None].float(), sample.extrinsics[None].float())
    model = DDRNet(DDRNetConfig.official_ddrnet()).eval()
    scopes, shapes = {}, {}

    def enter(k, features):
        shapes[f"stage{k + 1}"] = (*features.shape[:3], model.config.num_hypotheses[k], *features.shape[3:])
        scopes[k] = record_function(f"stage{k + 1}")
        scopes[k].__enter__()

    for k, stage in enumerate(model.stages):
        stage.register_forward_pre_hook(lambda m, args, k=k: enter(k, args[0]))
        stage.register_forward_hook(lambda m, args, out, k=k: scopes.pop(k).__exit__(None, None, None))
    with torch.inference_mode():
        model(imgs, cams, depth_values)  # warm-up (and the kernel's first build)
        with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
            start = time.perf_counter()
            model(imgs, cams, depth_values)
            wall = time.perf_counter() - start
    return prof, wall, shapes


def phases(prof, shapes) -> dict:
    """``{(stage, phase): {"seconds", "flops", "bytes", "calls"}}`` from the profiler's events."""
    ranges = sorted((e.time_range.start, e.time_range.end, e.name) for e in prof.events() if e.name in shapes)
    rows = defaultdict(lambda: {"seconds": 0.0, "flops": 0.0, "bytes": 0.0, "calls": 0})
    for event in prof.events():
        if event.name in shapes:
            continue
        stage = next((name for start, end, name in ranges if start <= event.time_range.start <= end), "features")
        if "mkldnn::_convolution" in event.name:
            kind = ("3D " if len(event.input_shapes[0]) == 5 else "2D ") + (
                "transposed conv" if "transpose" in event.name else "conv"
            )
            row = rows[(stage, kind)]
            row["flops"] += conv_flops(event)
        elif event.name == "native warp+variance":
            B, V, C, D, H, W = shapes[stage]
            row = rows[(stage, "warp + variance")]
            row["bytes"] += 4.0 * B * C * H * W * (1 + V / D)  # this plane written, its share of the features read
            row["samples"] = row.get("samples", 0.0) + 1.0 * B * (V - 1) * H * W * C
        elif event.name == "aten::copy_":
            row = rows[(stage, "layout copies")]
            row["bytes"] += 2.0 * 4 * math.prod(event.input_shapes[0]) if event.input_shapes else 0.0
        else:
            row = rows[(stage, "other")]
        row["seconds"] += event.self_cpu_time_total / 1e6
        row["calls"] += 1
    return dict(rows)


def table(rows, rates) -> list[dict]:
    out = []
    for (stage, phase), row in sorted(rows.items(), key=lambda item: (item[0][0] != "features", item[0])):
        entry = {"stage": stage, "phase": phase, "seconds": round(row["seconds"], 3), "calls": row["calls"]}
        if row["flops"]:
            entry["gflops"] = round(row["flops"] / row["seconds"] / 1e9, 1)
            entry["of_sgemm"] = round(entry["gflops"] / rates["sgemm_gflops"], 3)
        if row["bytes"]:
            entry["gbs"] = round(row["bytes"] / row["seconds"] / 1e9, 1)
            entry["of_copy"] = round(entry["gbs"] / rates["copy_gbs"], 3)
        if "samples" in row:
            entry["gsamples_s"] = round(row["samples"] / row["seconds"] / 1e9, 2)
        out.append(entry)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, nargs=2, default=(1184, 1600), metavar=("H", "W"))
    parser.add_argument("--views", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, help="also write the rates and the table here")
    args = parser.parse_args()
    rates = machine_rates()
    prof, wall, shapes = profile_forward(args.size, args.views, args.seed)
    rows = table(phases(prof, shapes), rates)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; {args.size[0]}x{args.size[1]} V={args.views}")
    print(f"machine: sgemm {rates['sgemm_gflops']:.0f} GFLOP/s, bf16 GEMM {rates['bf16_gemm_gflops']:.0f} GFLOP/s, "
          f"copy {rates['copy_gbs']:.0f} GB/s; one forward {wall:.2f} s (profiled)\n")  # fmt: skip
    print("| stage | phase | time (s) | calls | GFLOP/s | of sgemm | GB/s | of copy | G samples/s |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in rows:
        cells = [r.get(key, "") for key in ("gflops", "of_sgemm", "gbs", "of_copy", "gsamples_s")]
        print(
            f"| {r['stage']} | {r['phase']} | {r['seconds']:.2f} | {r['calls']} | " + " | ".join(map(str, cells)) + " |"
        )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        payload = {"size": list(args.size), "views": args.views, "machine": rates, "wall_s": wall, "phases": rows}
        args.json.write_text(json.dumps(payload, indent=1) + "\n")


if __name__ == "__main__":
    main()
