"""Depth errors of shipped DDRNet weights on held-out *classic* synthetic scenes (noise textures, DTU-like
rig), against the same network untrained and a no-learning plane sweep.

    python examples/evaluate_synthetic.py --weights synthetic-v1 --scenes 24 --seed 7
    python examples/evaluate_synthetic.py --checkpoint runs/synthetic/model_000009.ckpt

The scenes come from ``SyntheticMVSDataset`` with a seed that training never used (training used
data seed 0, its validation seed 1). For realistic held-out scenes, per condition and against stronger
classical sweeps, use ``mvsblocks panel`` (docs/weights.md).
"""

from __future__ import annotations

import argparse

import torch

from mvsblocks.baselines import plane_sweep
from mvsblocks.geometry import casmvsnet_projection_matrices
from mvsblocks.metrics import depth_errors, range_stats
from mvsblocks.models import DDRNet, load_checkpoint_file
from mvsblocks.synthetic import SyntheticMVSDataset


def _model(args) -> DDRNet:
    if args.checkpoint is None:
        return DDRNet.pretrained(args.weights)
    from mvsblocks.apps.training import model_config_from_dict, read_training_checkpoint

    payload = read_training_checkpoint(args.checkpoint)
    model = DDRNet(model_config_from_dict(payload["config"]))
    model.load_state_dict(load_checkpoint_file(args.checkpoint))
    return model.eval()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=24)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--height", type=int, default=128)
    parser.add_argument("--width", type=int, default=160)
    parser.add_argument("--views", type=int, default=3)
    parser.add_argument("--weights", default="synthetic", help="shipped weights (DDRNet.pretrained name)")
    parser.add_argument("--checkpoint", default=None, help="a training checkpoint instead of the shipped weights")
    args = parser.parse_args()
    trained = _model(args)
    torch.manual_seed(0)
    untrained = DDRNet(trained.config).eval()
    data = SyntheticMVSDataset(args.scenes, seed=args.seed, num_views=args.views, height=args.height, width=args.width)
    names = ("DDRNet (trained)", "DDRNet (untrained)", "plane sweep (no learning)")
    sums = {n: torch.zeros(5, dtype=torch.float64) for n in names}
    coverage = {n: torch.zeros(4, dtype=torch.float64) for n in names[:2]}
    with torch.inference_mode():
        for i in range(len(data)):
            item = data[i]
            imgs, proj, dv = item["imgs"][None], item["proj_matrices"], item["depth_values"][None]
            layout = {k: v[None] for k, v in proj.items()}
            interval = float(dv[0, 1] - dv[0, 0])
            gt, mask = item["depth"]["stage3"][None], item["mask"]["stage3"][None]
            outputs = {names[0]: trained(imgs, layout, dv), names[1]: untrained(imgs, layout, dv)}
            estimates = {n: o.depth for n, o in outputs.items()}
            full = casmvsnet_projection_matrices(layout["stage3"])
            estimates[names[2]] = plane_sweep(imgs, full, dv, window=5)
            for name, depth in estimates.items():
                e = depth_errors(depth, gt, mask, thresholds=(interval, 2 * interval, 4 * interval))
                sums[name] += torch.tensor([e.mae, e.median, *e.within], dtype=torch.float64)
            for name, out in outputs.items():
                s1 = range_stats(
                    out["stage2"]["range_lo"],  # the range stage 1 proposed, at its resolution
                    out["stage2"]["range_hi"],
                    item["depth"]["stage1"][None],
                    item["mask"]["stage1"][None],
                )
                s2 = range_stats(
                    out["stage3"]["range_lo"],  # the range stage 2 proposed, at its resolution
                    out["stage3"]["range_hi"],
                    item["depth"]["stage2"][None],
                    item["mask"]["stage2"][None],
                )
                coverage[name] += torch.tensor([s1.coverage, s1.mean_length, s2.coverage, s2.mean_length])
    n = len(data)
    print(
        f"{n} held-out synthetic scenes (seed {args.seed}), {args.views} views of {args.height}x{args.width}; "
        "errors of the final depth over the ground-truth mask, thresholds in sweep intervals"
    )
    print(f"{'method':28s} {'MAE mm':>8s} {'median mm':>10s} {'<=1 int':>8s} {'<=2 int':>8s} {'<=4 int':>8s}")
    for name, total in sums.items():
        mae, median, w1, w2, w4 = (total / n).tolist()
        print(f"{name:28s} {mae:8.2f} {median:10.2f} {100 * w1:7.1f}% {100 * w2:7.1f}% {100 * w4:7.1f}%")
    print(
        f"\n{'range for the next stage':28s} {'stage-1 coverage':>17s} {'mean length mm':>15s} "
        f"{'stage-2 coverage':>17s} {'mean length mm':>15s}"
    )
    for name, total in coverage.items():
        c1, l1, c2, l2 = (total / n).tolist()
        print(f"{name:28s} {100 * c1:16.1f}% {l1:15.1f} {100 * c2:16.1f}% {l2:15.1f}")


if __name__ == "__main__":
    main()
