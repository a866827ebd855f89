"""bf16 autocast against float32 on the held-out synthetic panel: what the faster convolutions cost in depth.

    python benchmarks/bf16_panel.py --scenes 4 --json benchmarks/results/bf16_panel.json

Runs ``mvsblocks.apps.panel.run_panel`` with the shipped weights twice on the same scenes, once in float32
(the default kernels) and once under ``torch.autocast("cpu", dtype=torch.bfloat16)``, and prints per
condition bad@τ, bad@2τ and the MAE of both, and the panel's time. (The cost volume is always sampled and
aggregated in float32; autocast rounds the convolutions' inputs and weights.)
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from mvsblocks.apps.panel import PanelConfig, run_panel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=4, help="scenes per condition")
    parser.add_argument("--weights", default="synthetic")
    parser.add_argument("--json", type=Path, help="also write both reports here")
    args = parser.parse_args()
    config = PanelConfig(weights=(args.weights,), baselines=(), scenes=args.scenes)
    reports, seconds = {}, {}
    for label in ("float32", "bf16 autocast"):
        start = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=label != "float32"):
            reports[label] = run_panel(config)
        seconds[label] = time.perf_counter() - start
    method = reports["float32"]["methods"][0]
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; {method}, {args.scenes} scenes per condition")
    print("| condition | bad@τ fp32 | bad@τ bf16 | bad@2τ fp32 | bad@2τ bf16 | MAE fp32 | MAE bf16 |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for condition, per_method in reports["float32"]["conditions"].items():
        a, b = per_method[method], reports["bf16 autocast"]["conditions"][condition][method]
        cells = [f"{100 * a['bad_1']:.1f} %", f"{100 * b['bad_1']:.1f} %", f"{100 * a['bad_2']:.1f} %",
                 f"{100 * b['bad_2']:.1f} %", f"{a['mae']:.3g}", f"{b['mae']:.3g}"]  # fmt: skip
        print(f"| {condition} | " + " | ".join(cells) + " |")
    print(f"panel time: float32 {seconds['float32']:.1f} s, bf16 autocast {seconds['bf16 autocast']:.1f} s")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"seconds": seconds, "reports": reports}, indent=1) + "\n")


if __name__ == "__main__":
    main()
