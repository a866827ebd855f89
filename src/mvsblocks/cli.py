"""The ``mvsblocks`` command: ``demo``, ``generate``, ``train``.

Run ``mvsblocks --help`` or ``python -m mvsblocks --help``. Every option is a settings field
(:mod:`mvsblocks.cli_options`, :class:`~mvsblocks.training.TrainConfig`), checked where the options are
made, before anything is written; errors are reported with the flags' names
(:func:`mvsblocks.settings.flag_message`) and exit status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
from collections.abc import Sequence
from typing import Optional

from mvsblocks import settings
from mvsblocks.cli_options import DemoOptions, GenerateOptions, options_from_args

__all__ = ["main"]


def _progress(iterable, **kwargs):
    try:
        from tqdm.auto import tqdm
    except ImportError:  # tqdm is an optional extra: degrade to a plain iterator
        return iterable
    return tqdm(iterable, **kwargs)


def _demo(args: argparse.Namespace) -> int:
    import torch

    from mvsblocks.data.synthetic import Difficulty, make_sample

    options = options_from_args(DemoOptions, args)
    torch.manual_seed(options.seed)
    results: list = []
    sample = None
    for step in _progress(range(3), desc="demo", unit="step"):
        if step == 0:
            size = {"num_views": options.num_views, "height": options.height, "width": options.width}
            difficulty = Difficulty(num_objects=4)
            sample = make_sample(
                options.seed, **size, num_depth=options.num_depth, difficulty=difficulty, with_points=False
            )
        elif step == 1:
            results.append(_plane_sweep_report(sample))
        else:
            results.extend(_pretrained_report(sample))
    interval = float(sample.depth_values[1] - sample.depth_values[0])
    print(
        f"analytic scene: seed {options.seed}, {options.num_views} views of {options.height}x{options.width}, "
        f"{options.num_depth} planes from {float(sample.depth_values[0]):.1f} mm, interval {interval:.2f} mm"
    )
    for name, e, _ in results:
        within = ", ".join(f"{100 * w:5.1f}% <= {t:.1f} mm" for w, t in zip(e.within, e.thresholds))
        print(
            f"{name:28s} MAE {e.mae:7.2f} mm  median {e.median:6.2f} mm  RMSE {e.rmse:7.2f} mm  [{within}]"
            f"  over {e.count} px"
        )
    if options.save:
        _save_figure(options.save, sample, {name: depth for name, _, depth in results}, force=options.force)
        print(f"figure written to {options.save}")
    return 0


def _errors(depth, sample):
    from mvsblocks.metrics import depth_errors

    interval = float(sample.depth_values[1] - sample.depth_values[0])
    thresholds = (interval, 2 * interval, 4 * interval)
    return depth_errors(depth, sample.depth_ms["stage3"], sample.mask_ms["stage3"], thresholds=thresholds)


def _plane_sweep_report(sample):
    """The no-learning baseline: variance of raw intensities, 5x5 box filter, winner-take-all."""
    from mvsblocks.baselines import plane_sweep
    from mvsblocks.geometry import projection_matrices

    proj = projection_matrices(sample.intrinsics, sample.extrinsics)[None].float()
    depth = plane_sweep(sample.images[None].float(), proj, sample.depth_values[None].float(), window=5)[0]
    return ("plane sweep (no learning)", _errors(depth, sample), depth)


def _save_figure(path: str, sample, depths: dict, force: bool) -> None:
    """Reference image, ground truth, each estimate and its error map, in one PNG."""
    import os

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as error:
        raise ImportError("--save needs matplotlib: pip install 'mvsblocks[cli]'") from error
    if os.path.exists(path) and not force:
        raise FileExistsError(f"{path} exists; pass --force to overwrite it")
    gt, mask = sample.depth_ms["stage3"], sample.mask_ms["stage3"]
    lo, hi = float(gt[mask].min()), float(gt[mask].max())
    interval = float(sample.depth_values[1] - sample.depth_values[0])
    columns = 2 + len(depths)
    fig, axes = plt.subplots(2, columns, figsize=(3.2 * columns, 5.6), squeeze=False)
    axes[0, 0].imshow(sample.images[0].permute(1, 2, 0).clamp(0, 1).numpy())
    axes[0, 0].set_title("reference view")
    shown = axes[0, 1].imshow(gt.masked_fill(~mask, float("nan")).numpy(), vmin=lo, vmax=hi, cmap="viridis")
    axes[0, 1].set_title("ground truth depth (mm)")
    fig.colorbar(shown, ax=axes[0, 1], fraction=0.046)
    for i, (name, depth) in enumerate(depths.items()):
        axes[0, 2 + i].imshow(depth.masked_fill(~mask, float("nan")).numpy(), vmin=lo, vmax=hi, cmap="viridis")
        axes[0, 2 + i].set_title(name)
        error = (depth - gt).abs().masked_fill(~mask, float("nan")) / interval
        image = axes[1, 2 + i].imshow(error.numpy(), vmin=0, vmax=4, cmap="magma")
        axes[1, 2 + i].set_title(f"|error| / {interval:.1f} mm interval")
        fig.colorbar(image, ax=axes[1, 2 + i], fraction=0.046)
    for ax in axes.flat:
        ax.set_axis_off()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _pretrained_report(sample):
    """The shipped DDRNet on the same scene, when weights ship with the package."""
    import torch

    from mvsblocks.geometry import Cameras
    from mvsblocks.models import DDRNet

    try:
        model = DDRNet.pretrained("synthetic")
    except ValueError as error:
        logging.getLogger(__name__).info("no shipped weights: %s", error)
        return []
    cams = Cameras(sample.intrinsics[None].float(), sample.extrinsics[None].float())
    with torch.inference_mode():
        depth = model(sample.images[None].float(), cams, sample.depth_values[None].float()).depth[0]
    return [("DDRNet (shipped weights)", _errors(depth, sample), depth)]


def _generate(args: argparse.Namespace) -> int:
    from mvsblocks.data.synthetic import write_synthetic_scenes

    options = options_from_args(GenerateOptions, args)
    paths = write_synthetic_scenes(args.root, **dataclasses.asdict(options), progress=_progress)
    print(f"wrote {len(paths)} scene(s) in the evaluation layout under {args.root}")
    return 0


def _subcommand(sub, name: str, help: str, func, flags: dict) -> argparse.ArgumentParser:
    parser = sub.add_parser(name, help=help, description=help)
    parser.set_defaults(func=func, flags=flags)
    return parser


def _build_parser() -> argparse.ArgumentParser:
    from mvsblocks.training import TrainConfig, add_train_arguments

    parser = argparse.ArgumentParser(prog="mvsblocks", description="Multi-view stereo building blocks (DDR-Net).")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details (default: off)")
    sub = parser.add_subparsers(dest="command", required=True)

    text = "plane sweep (and the shipped DDRNet) on an analytic scene; prints errors"
    demo = _subcommand(sub, "demo", text, _demo, settings.flag_names(DemoOptions))
    settings.add_arguments(demo, DemoOptions)

    text = "write synthetic scenes in the evaluation layout (images, cams, depths, masks, pair.txt)"
    gen = _subcommand(sub, "generate", text, _generate, {**settings.flag_names(GenerateOptions), "root": "OUT"})
    gen.add_argument("root", metavar="OUT", help="output folder (created if missing)")
    settings.add_arguments(gen, GenerateOptions)

    text = "train DDRNet (or the fixed/variance baselines)"
    train = _subcommand(sub, "train", text, _train, {**settings.flag_names(TrainConfig), "config": "--config"})
    add_train_arguments(train)
    return parser


def _train(args: argparse.Namespace) -> int:
    from mvsblocks.training import run_from_args

    result = run_from_args(args, progress=_progress)
    if result.checkpoint is not None:  # rank 0 writes, and reports
        print(f"trained to epoch {result.epoch + 1}, step {result.step}; checkpoint {result.checkpoint}")
        if result.metrics:
            last = result.metrics[-1]
            shown = {k: v for k, v in last.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
            print("last validation: " + ", ".join(f"{k} {v:.4g}" for k, v in shown.items()))
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of the ``mvsblocks`` console script."""
    parser = _build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(message)s")
    try:
        return int(args.func(args) or 0)
    except (FileExistsError, FileNotFoundError, ValueError, ImportError, FloatingPointError) as error:
        # FloatingPointError: mvsblocks.training.NonFiniteError (a non-finite loss, gradient or weight)
        print(f"mvsblocks {args.command}: error: {settings.flag_message(str(error), args.flags)}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
