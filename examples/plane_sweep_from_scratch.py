"""Plane-sweep stereo from the blocks alone, with no learned weights, on an analytic scene with exact depth.

The source images are warped onto fronto-parallel planes with ``homography_warp``; their variance across
the views (computed by hand here, and checked against ``cost_volume``, which builds the same volume)
is averaged over the colour channels and box-filtered; depth is then the winner-take-all plane or the
soft-argmin ``SoftArgmin(input="cost")`` of the cost. Both are compared with the exact ground truth
(mean absolute error and the share of pixels within one and two plane spacings).

    python examples/plane_sweep_from_scratch.py
    python examples/plane_sweep_from_scratch.py --height 128 --width 160 --planes 128 --out sweep.png
"""

from __future__ import annotations

import argparse

import torch

from mvsblocks import SoftArgmin, cost_volume, homography_warp, homography_warp_with_mask
from mvsblocks.baselines import box_filter
from mvsblocks.geometry import projection_matrices
from mvsblocks.metrics import DepthErrors, depth_errors
from mvsblocks.synthetic import SyntheticSample, make_sample


def warped_variance(images: torch.Tensor, proj: torch.Tensor, planes: torch.Tensor) -> torch.Tensor:
    """Variance over the views of the images warped onto the reference, ``(B, C, D, H, W)``.

    Args:
        images: ``(B, V, C, H, W)``, view 0 the reference.
        proj: ``(B, V, 4, 4)`` projection matrices at the image resolution.
        planes: ``(B, D)`` fronto-parallel depth planes of the reference camera.
    """
    D = planes.shape[1]
    reference = images[:, 0].unsqueeze(2).expand(-1, -1, D, -1, -1)  # (B, C, D, H, W)
    total, total_sq = reference.clone(), reference.square()
    for view in range(1, images.shape[1]):
        warped = homography_warp(images[:, view], proj[:, view], proj[:, 0], planes)  # (B, C, D, H, W)
        total, total_sq = total + warped, total_sq + warped.square()
    mean = total / images.shape[1]
    return total_sq / images.shape[1] - mean.square()


def matching_cost(variance: torch.Tensor, radius: int) -> torch.Tensor:
    """The channel-mean variance ``(B, D, H, W)``, box-filtered over ``(2 radius + 1)²`` windows."""
    return box_filter(variance.mean(dim=1), radius)


def winner_take_all(cost: torch.Tensor, planes: torch.Tensor) -> torch.Tensor:
    """The plane of lowest cost per pixel, ``(B, H, W)``."""
    index = cost.argmin(dim=1, keepdim=True)
    return planes[:, :, None, None].expand_as(cost).gather(1, index).squeeze(1)


def soft_depth(cost: torch.Tensor, planes: torch.Tensor, sharpness: float) -> torch.Tensor:
    """Soft-argmin of the cost, each pixel's cost scaled to ``sharpness`` units of its spread over D."""
    spread = cost.std(dim=1, keepdim=True).clamp_min(1e-12)
    return SoftArgmin(input="cost")(sharpness * cost / spread, planes).depth


def seen_by_every_source(depth: torch.Tensor, mask: torch.Tensor, proj: torch.Tensor) -> torch.Tensor:
    """Pixels whose exact 3D point projects inside every source image, ``(B, H, W)`` bool (occlusion ignored)."""
    hypotheses = torch.where(mask, depth, depth[mask].mean()).unsqueeze(1)  # (B, 1, H, W), positive everywhere
    seen = mask.clone()
    for view in range(1, proj.shape[1]):
        dummy = torch.zeros(depth.shape[0], 1, *depth.shape[-2:])  # only the validity mask is used
        seen &= homography_warp_with_mask(dummy, proj[:, view], proj[:, 0], hypotheses).mask[:, 0]
    return seen


def report(name: str, errors: DepthErrors, spacing: float) -> None:
    shares = zip(errors.within, errors.thresholds)
    within = ", ".join(f"{share:6.1%} within {t / spacing:.0f} plane(s)" for share, t in shares)
    print(f"  {name:<15} MAE {errors.mae:8.3f}  median {errors.median:8.3f}  {within}")


def save_figure(path: str, sample: SyntheticSample, estimate: torch.Tensor) -> None:
    """Reference image, estimated depth and ground-truth depth side by side (needs matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    gt, mask = sample.depth_ms["stage3"], sample.mask_ms["stage3"]
    lo, hi = float(gt[mask].min()), float(gt[mask].max())
    figure, axes = plt.subplots(1, 3, figsize=(12, 3.5))
    axes[0].imshow(sample.images[0].permute(1, 2, 0).clamp(0, 1).numpy())
    axes[1].imshow(estimate.numpy(), vmin=lo, vmax=hi, cmap="viridis")
    axes[2].imshow(torch.where(mask, gt, torch.nan).numpy(), vmin=lo, vmax=hi, cmap="viridis")
    for axis, title in zip(axes, ("reference image", "winner-take-all depth", "exact depth")):
        axis.set_title(title)
        axis.axis("off")
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--height", type=int, default=96, help="image height, a multiple of 32")
    parser.add_argument("--width", type=int, default=128, help="image width, a multiple of 32")
    parser.add_argument("--planes", type=int, default=64, help="fronto-parallel planes D of the sweep")
    parser.add_argument("--views", type=int, default=3, help="views V (reference + sources)")
    parser.add_argument("--radius", type=int, default=2, help="box-filter radius (0: no aggregation)")
    parser.add_argument("--sharpness", type=float, default=32.0, help="soft-argmin cost scale, in cost spreads")
    parser.add_argument("--seed", type=int, default=0, help="scene seed")
    parser.add_argument("--out", default=None, help="write a PNG of reference / estimate / ground truth here")
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    sample = make_sample(args.seed, num_views=args.views, height=args.height, width=args.width, num_depth=args.planes)
    images = sample.images[None]  # (1, V, 3, H, W)
    proj = projection_matrices(sample.intrinsics, sample.extrinsics)[None]  # (1, V, 4, 4)
    planes = sample.depth_values[None]  # (1, D)
    spacing = float(planes[0, 1] - planes[0, 0])
    with torch.no_grad():
        variance = warped_variance(images, proj, planes)
        mismatch = float((variance - cost_volume(images, proj, planes)).abs().max())
        cost = matching_cost(variance, args.radius)
        wta, soft = winner_take_all(cost, planes), soft_depth(cost, planes, args.sharpness)
    gt, mask = sample.depth_ms["stage3"][None], sample.mask_ms["stage3"][None]
    regions = {"all pixels": mask, "in frame": seen_by_every_source(gt, mask, proj)}
    first, last = float(planes[0, 0]), float(planes[0, -1])
    print(f"scene: {args.views} views of {args.height}x{args.width}, {args.planes} planes in [{first:.1f}, {last:.1f}]")
    print(f"plane spacing {spacing:.3f}; hand-built variance vs cost_volume: max |diff| {mismatch:.2e}")
    for region, pixels in regions.items():
        print(f"{region}: {int(pixels.sum())} pixels")
        for name, estimate in (("winner-take-all", wta), ("soft-argmin", soft)):
            report(name, depth_errors(estimate, gt, pixels, thresholds=(spacing, 2 * spacing)), spacing)
    if args.out is not None:
        save_figure(args.out, sample, wta[0])
        print(f"figure: {args.out}")


if __name__ == "__main__":
    main()
