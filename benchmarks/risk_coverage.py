"""Risk-coverage of the confidences fusion filters with: the network's against the plane sweep's.

On held-out realistic scenes of the panel (``mvsblocks.apps.panel``: held-out textures and seeds, each
condition), both estimators of ``mvsblocks reconstruct`` run on the same batches. The network gets two rows:
``network_confidence`` (the stages with the match check) and the last stage's confidence that ``reconstruct``
writes (the official one); the sweep's is its own. All are range-aware. Pixels are pooled over the scenes, sorted by
confidence (most confident first), and at each share kept (coverage) the risk is the bad@tau rate of the
kept pixels (tau: one pixel of reprojection in the best source view). A confidence that ranks errors well
has a low area under the curve (AURC) relative to the best possible ordering of the same errors:
the excess ``E-AURC = AURC - AURC_oracle`` is what the ranking costs, and AUROC is the chance that a
good pixel outranks a bad one.

    python benchmarks/risk_coverage.py --scenes 8 --out docs/risk_coverage.json \
        --figure docs/figures/reconstruction/risk_coverage.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from mvsblocks.apps.estimators import network_estimator
from mvsblocks.apps.reconstruct import ReconstructConfig
from mvsblocks.apps.reconstruct.depth_stage import network_confidence
from mvsblocks.apps.reconstruct.estimators import depth_estimator, estimate_view
from mvsblocks.apps.reconstruct.views import ViewBatch
from mvsblocks.geometry import Cameras
from mvsblocks.metrics import reprojection_tolerance
from mvsblocks.synthetic import CONDITIONS, RealisticMVSDataset, item_seed

COVERAGES = np.linspace(0.05, 1.0, 20)


def _batches(scenes: int, conditions: list[str], height: int, width: int):
    for index, name in enumerate(conditions):
        data = RealisticMVSDataset(
            scenes,
            seed=item_seed(1000, tuple(CONDITIONS).index(name)),
            split="heldout",
            num_views=2 if name == "stereo" else 3,
            height=height,
            width=width,
            num_depth=192,
            realism=CONDITIONS[name],
        )  # fmt: skip  (the panel's scenes: mvsblocks.apps.panel.run.panel_datasets)
        for item in range(scenes):
            sample = data.sample(item, with_points=False)
            cameras = Cameras(sample.intrinsics[None], sample.extrinsics[None])
            batch = ViewBatch(sample.images[None], cameras, sample.depth_values[None], None, None)
            yield name, sample, batch


def _curve(error_ok: np.ndarray, confidence: np.ndarray) -> dict:
    order = np.argsort(-confidence, kind="stable")
    bad = (~error_ok[order]).astype(np.float64)
    kept = np.arange(1, bad.size + 1)
    risk = np.cumsum(bad) / kept
    oracle = np.cumsum(np.sort(bad)) / kept
    at = [float(risk[max(0, round(c * bad.size) - 1)]) for c in COVERAGES]
    good, bad_c = confidence[error_ok], confidence[~error_ok]
    ranks = np.argsort(np.argsort(np.concatenate([good, bad_c]), kind="stable"), kind="stable") + 1.0
    auroc = (ranks[: good.size].sum() - good.size * (good.size + 1) / 2) / max(1, good.size * bad_c.size)
    return {"risk": at, "aurc": float(risk.mean()), "e_aurc": float(risk.mean() - oracle.mean()),
            "auroc": float(auroc), "bad_rate": float(bad.mean()), "pixels": int(bad.size)}  # fmt: skip


NETWORK = "network (stages x match check)"
LAST_STAGE = "network (last stage, what reconstruct writes)"
SWEEP = "plane sweep (census)"


def _estimates(network, sweep, batch):
    """``(name, (depth, confidence))`` of each method on one batch; the network runs once for both of its rows."""
    out = network(batch.imgs, batch.cameras, batch.depth_values)
    yield NETWORK, (out.depth[0], network_confidence(out.outputs, batch))
    yield LAST_STAGE, (out.depth[0], out.confidence[0])
    yield SWEEP, estimate_view(sweep, batch)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=8, help="scenes per condition")
    parser.add_argument("--conditions", nargs="+", default=list(CONDITIONS))
    parser.add_argument("--height", type=int, default=192)
    parser.add_argument("--width", type=int, default=256)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--figure", type=Path, default=None)
    args = parser.parse_args()
    torch.set_grad_enabled(False)
    device = torch.device("cpu")
    network = network_estimator(None, device)
    sweep = depth_estimator(ReconstructConfig(method="plane-sweep"), device)
    pooled = {name: ([], []) for name in (NETWORK, LAST_STAGE, SWEEP)}
    for _, sample, batch in _batches(args.scenes, args.conditions, args.height, args.width):
        gt, mask = sample.depth_ms["stage3"].double(), sample.mask_ms["stage3"]
        tol = reprojection_tolerance(gt, sample.intrinsics, sample.extrinsics)
        for name, (depth, conf) in _estimates(network, sweep, batch):
            ok = (depth.double() - gt).abs() <= tol
            pooled[name][0].append(ok[mask].numpy())
            pooled[name][1].append(conf[mask].double().numpy())
    result = {"coverage": COVERAGES.tolist(), "scenes_per_condition": args.scenes, "conditions": args.conditions,
              "size": [args.height, args.width], "methods": {}}  # fmt: skip
    for name, (oks, confs) in pooled.items():
        result["methods"][name] = _curve(np.concatenate(oks), np.concatenate(confs))
        row = result["methods"][name]
        print(
            f"{name:36s} bad@tau {100 * row['bad_rate']:5.1f} %  AURC {row['aurc']:.4f}  "
            f"E-AURC {row['e_aurc']:.4f}  AUROC {row['auroc']:.3f}  risk at 50 % kept {100 * row['risk'][9]:.1f} %"
        )
    args.out.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    if args.figure is not None:
        _figure(result, args.figure)


def _figure(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.2, 3.6), dpi=150)
    for name, row in result["methods"].items():
        ax.plot(np.array(result["coverage"]) * 100, np.array(row["risk"]) * 100, marker="o", markersize=3,
                label=f"{name} (E-AURC {row['e_aurc']:.3f}, AUROC {row['auroc']:.2f})")  # fmt: skip
    ax.set_xlabel("pixels kept, most confident first (%)")
    ax.set_ylabel("bad @ τ among the kept (%)")
    ax.set_title("Risk-coverage on the held-out panel scenes", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)


if __name__ == "__main__":
    main()
