"""Figures of docs/weights.md: one realistic scene per panel condition, and the training curve of a run.

    python examples/realistic_figures.py --out docs/figures                       # the scenes mosaic
    python examples/realistic_figures.py --out docs/figures --metrics docs/training/realistic.jsonl \
        docs/training/realistic-wide.jsonl      # the curve of consecutive runs (phase 1, then phase 2)
    python examples/realistic_figures.py --out docs/figures --compare docs/training/full-inverse.jsonl \
        docs/training/full-uniform.jsonl        # runs side by side (validation curves of each)

The scenes are the panel's held-out ones (`mvsblocks panel` with its default seed), first of each condition.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import torch

from mvsblocks.apps.panel import PanelConfig, panel_datasets


def scenes_figure(out: Path, height: int, width: int) -> Path:
    data = panel_datasets(PanelConfig(scenes=1, height=height, width=width))
    fig, axes = plt.subplots(len(data), 4, figsize=(10, 2.0 * len(data)))
    for row, (name, dataset) in zip(axes, data.items()):
        sample = dataset.sample(0, with_points=False)
        depth, mask = sample.depth_ms["stage3"], sample.mask_ms["stage3"]
        for col, ax in enumerate(row):
            ax.set_axis_off()
            if col < 3 and col < sample.images.shape[0]:
                ax.imshow(sample.images[col].permute(1, 2, 0).clamp(0, 1).numpy())
                ax.set_title(f"{name}: view {col}" if col == 0 else f"view {col}", fontsize=8)
            elif col == 3:
                ax.imshow(torch.where(mask, depth, torch.nan).numpy(), cmap="turbo")
                ax.set_title("exact depth (view 0)", fontsize=8)
    fig.tight_layout()
    path = out / "realistic_scenes.jpg"
    fig.savefig(path, dpi=72, pil_kwargs={"quality": 85})
    return path


def _validation_records(path: Path) -> list[dict]:
    """A run's ``metrics.jsonl`` records that carry validation metrics."""
    return [r for r in map(json.loads, filter(str.strip, path.read_text().splitlines())) if "val_loss" in r]


def _save(fig, right, out: Path, name: str, legend_size: int) -> Path:
    """Label the right panel (epochs, %), lay out and save the figure as ``out / name``."""
    right.set_xlabel("epoch")
    right.set_ylabel("%")
    right.legend(fontsize=legend_size)
    fig.tight_layout()
    path = out / name
    fig.savefig(path, dpi=80)
    return path


def curve_figure(out: Path, metrics: list[Path]) -> Path:
    """The curve of consecutive runs (their epochs follow one another): losses and validation accuracy."""
    records = [r for path in metrics for r in _validation_records(path)]
    epochs = list(range(1, len(records) + 1))
    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.2))
    left.plot(epochs, [r["train_loss"] for r in records], "o-", label="train loss")
    left.plot(epochs, [r["val_loss"] for r in records], "s-", label="validation loss")
    left.set_xlabel("epoch")
    left.legend()
    for key, label in (("within_1", "≤ 1 interval"), ("within_4", "≤ 4 intervals")):
        right.plot(epochs, [100 * r[key] for r in records], "o-", label=f"validation {label}")
    right.plot(epochs, [100 * r["stage2_coverage"] for r in records], "s--", label="stage-2 coverage")
    return _save(fig, right, out, "realistic_training.png", 8)


def compare_figure(out: Path, metrics: list[Path]) -> Path:
    """The validation curves of independent runs side by side, one colour per run (named by its file)."""
    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.2))
    for index, path in enumerate(metrics):
        records, colour = _validation_records(path), f"C{index}"
        epochs = list(range(1, len(records) + 1))
        left.plot(epochs, [r["mae"] for r in records], "o-", color=colour, label=path.stem)
        right.plot(
            epochs, [100 * r["within_1"] for r in records], "o-", color=colour, label=f"{path.stem}: ≤ 1 interval"
        )
        right.plot(
            epochs,
            [100 * r["stage2_coverage"] for r in records],
            "s--",
            color=colour,
            label=f"{path.stem}: stage-2 cov.",
        )
    left.set_xlabel("epoch")
    left.set_ylabel("validation MAE (mm)")
    left.legend(fontsize=8)
    return _save(fig, right, out, "realistic_compare.png", 7)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/figures"))
    parser.add_argument("--metrics", type=Path, nargs="*", default=(), help="runs' metrics.jsonl (adds the curve)")
    parser.add_argument("--compare", type=Path, nargs="*", default=(), help="independent runs' metrics.jsonl")
    parser.add_argument("--height", type=int, default=192)
    parser.add_argument("--width", type=int, default=256)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    print(scenes_figure(args.out, args.height, args.width))
    if args.metrics:
        print(curve_figure(args.out, args.metrics))
    if args.compare:
        print(compare_figure(args.out, args.compare))


if __name__ == "__main__":
    main()
