"""Figures of the primer (docs/primer.md), each drawn from library calls on analytic synthetic scenes.

    python examples/primer_figures.py                              # writes docs/figures/primer/*.png
    python examples/primer_figures.py --out /tmp/p --height 64 --width 96   # toy size (the tests)

- ``plane_sweep``: one reference pixel's ray cut by depth planes, where each plane lands in a source view, the
  matching cost along the ray, and the winner-take-all depth of every pixel (``mvsblocks.baselines``);
- ``cost_slices``: three depth slices of the variance cost volume: each is low where the scene is at that depth;
- ``coarse_to_fine``: the range each stage of the shipped ``DDRNet.pretrained("synthetic")`` searched along one
  image row, around the exact depth;
- ``pipeline``: where REM and the clamp-refined loss sit in a stage, with the shapes of that run.

The scenes are analytic (``mvsblocks.synthetic``) with fixed seeds, so the figures are deterministic.
About 3 s on one CPU thread at 128×160.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import torch

# the block pages' figure helpers (the same palette PNGs); this folder is on sys.path when the script runs
from block_figures import _off, _rgb, _save

from mvsblocks import Cameras, DDRNet, cost_volume
from mvsblocks.baselines import plane_sweep
from mvsblocks.synthetic import make_realistic_sample, make_sample

SEED = 2  # the classic scene of the plane-sweep and cost-volume figures
NETWORK_SEED = 9  # the held-out realistic scene of the network figures (the block pages use it too)


def _classic_sample(height: int, width: int):
    return make_sample(SEED, num_views=3, height=height, width=width, num_depth=96, with_points=False)


def _pixel_to_follow(image: torch.Tensor, depth: torch.Tensor) -> tuple[int, int]:
    """``(v, u)`` of the most textured pixel (5×5 grey-level spread) away from depth edges and the border."""
    F = torch.nn.functional
    grey = image.mean(0, keepdim=True)[None]
    mean = F.avg_pool2d(grey, 5, 1, 2)
    std = (F.avg_pool2d(grey * grey, 5, 1, 2) - mean * mean).clamp(min=0)[0, 0]
    z = depth[None, None]
    smooth = ((F.max_pool2d(z, 9, 1, 4) + F.max_pool2d(-z, 9, 1, 4))[0, 0] < 0.02 * depth).clone()
    border = max(6, image.shape[-1] // 6)
    smooth[:border], smooth[-border:], smooth[:, :border], smooth[:, -border:] = False, False, False, False
    return divmod(int(torch.where(smooth, std, torch.zeros_like(std)).flatten().argmax()), image.shape[-1])


# ---------------------------------------------------------------- the plane sweep
def plane_sweep_figure(out: Path, height: int, width: int) -> Path:
    """A reference pixel's ray through the planes, its footprints in a source view, its cost, every pixel's argmin."""
    sample = _classic_sample(height, width)
    cameras = Cameras(sample.intrinsics[None], sample.extrinsics[None])
    proj = cameras.projection_matrices()  # (1, V, 4, 4): K [R | t] padded, at the image size
    planes = sample.depth_values[None]  # (1, D)
    depth = sample.depth_ms["stage3"]
    v, u = _pixel_to_follow(sample.images[0], depth)
    # the ray of (u, v) at every plane, projected into source view 1: x_1 ~ P_1 P_0^-1 (u d, v d, d, 1)
    d = planes[0]
    ray = torch.stack([u * d, v * d, d, torch.ones_like(d)])  # (4, D)
    hits = proj[0, 1] @ torch.linalg.inv(proj[0, 0]) @ ray
    hits = hits[:2] / hits[2:3]
    with torch.no_grad():
        volume = cost_volume(sample.images[None], proj, planes).mean(1)  # (1, D, H, W): variance, mean over RGB
        cost = torch.nn.functional.avg_pool2d(volume, 5, 1, 2)[0, :, v, u]  # over a 5×5 window, as the baseline
        wta = plane_sweep(sample.images[None], proj, planes, window=5)[0]
    interval = float(d[1] - d[0])
    within = float(((wta - depth).abs() <= 2 * interval).float().mean())
    fig, axes = plt.subplots(1, 5, figsize=(15, 3.0), gridspec_kw={"width_ratios": [1, 1, 1.3, 1, 1]})
    axes[0].imshow(_rgb(sample.images[0]))
    axes[0].plot(u, v, "o", ms=9, mfc="none", mec="w", mew=2)
    axes[0].set_title(f"reference view, pixel ({u}, {v})", fontsize=9)
    axes[1].imshow(_rgb(sample.images[1]))
    step = max(1, len(d) // 12)
    axes[1].scatter(hits[0, ::step].numpy(), hits[1, ::step].numpy(), c=d[::step].numpy(), cmap="turbo", s=14)
    best = int(cost.argmin())
    axes[1].plot(float(hits[0, best]), float(hits[1, best]), "o", ms=9, mfc="none", mec="w", mew=2)
    axes[1].set_xlim(-0.5, width - 0.5)
    axes[1].set_ylim(height - 0.5, -0.5)
    axes[1].set_title("source view: where the planes land", fontsize=9)
    axes[2].plot(d.numpy(), cost.numpy(), "C0-", lw=1.2)
    axes[2].axvline(float(depth[v, u]), color="k", ls="--", lw=1, label=f"exact depth {float(depth[v, u]):.0f} mm")
    axes[2].axvline(float(d[best]), color="C3", ls=":", lw=2, label=f"lowest cost {float(d[best]):.0f} mm")
    axes[2].set_xlabel(f"depth plane (mm), {len(d)} planes {interval:.1f} mm apart")
    axes[2].set_ylabel("variance over the 3 views, 5×5 mean")
    axes[2].set_title("matching cost along the ray", fontsize=9)
    axes[2].legend(fontsize=7)
    vmin, vmax = float(d[0]), float(d[-1])
    axes[3].imshow(wta.numpy(), cmap="turbo", vmin=vmin, vmax=vmax)
    axes[3].set_title(f"argmin, 5×5 window: {100 * within:.0f} % within 2 planes", fontsize=9)
    shown = axes[4].imshow(depth.numpy(), cmap="turbo", vmin=vmin, vmax=vmax)
    axes[4].set_title("exact depth", fontsize=9)
    fig.colorbar(shown, ax=axes[4], shrink=0.85, label="mm")
    for ax in (axes[0], axes[1], axes[3], axes[4]):
        _off(ax)
    fig.tight_layout()
    return _save(fig, out, "plane_sweep")


# ---------------------------------------------------------------- the cost volume
def cost_slices_figure(out: Path, height: int, width: int) -> Path:
    """Slices of the (D, H, W) variance cost at three planes, each beside the pixels whose exact depth is near it."""
    sample = _classic_sample(height, width)
    cameras = Cameras(sample.intrinsics[None], sample.extrinsics[None])
    planes = sample.depth_values[None]
    with torch.no_grad():
        cost = cost_volume(sample.images[None], cameras.projection_matrices(), planes).mean(1)[0]  # (D, H, W)
    depth = sample.depth_ms["stage3"]
    d = planes[0]
    interval = float(d[1] - d[0])
    quantiles = torch.quantile(depth.flatten(), torch.tensor([0.05, 0.25, 0.75]))
    picks = [int((d - q).abs().argmin()) for q in quantiles]
    top = float(torch.quantile(cost.flatten(), 0.95))
    fig, axes = plt.subplots(2, 3, figsize=(9.6, 5.0), constrained_layout=True)
    for column, j in enumerate(picks):
        shown = axes[0, column].imshow(cost[j].numpy(), cmap="magma_r", vmin=0, vmax=top)
        axes[0, column].set_title(f"cost at plane {j} ({float(d[j]):.0f} mm)", fontsize=9)
        near = (depth - d[j]).abs() <= 2 * interval
        axes[1, column].imshow(_rgb(sample.images[0]) * 0.35 + near[..., None].numpy() * 0.65)
        axes[1, column].set_title(f"exact depth within 2 planes ({100 * float(near.float().mean()):.0f} %)", fontsize=9)
    fig.colorbar(shown, ax=axes[0, :], shrink=0.8, label="variance (light: low)")
    for ax in axes.flat:
        _off(ax)
    return _save(fig, out, "cost_slices")


# ---------------------------------------------------------------- coarse to fine
def _network_run(height: int, width: int):
    sample = make_realistic_sample(NETWORK_SEED, num_views=3, height=height, width=width, split="heldout")
    model = DDRNet.pretrained("synthetic")
    cameras = Cameras(sample.intrinsics[None], sample.extrinsics[None])
    with torch.no_grad():
        out = model(sample.images[None], cameras, sample.depth_values[None])
    return sample, out


def coarse_to_fine_figure(out: Path, run) -> Path:
    """Per stage, the depths its planes spanned along the middle row, the estimate and the exact depth."""
    sample, result = run
    row = sample.images.shape[-2] // 2
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.3), sharey=True)
    for k, (ax, stage) in enumerate(zip(axes, result.stages), start=1):
        L = stage.hypotheses[0]  # (D, h, w): every pixel's planes at this stage's resolution
        scale = sample.images.shape[-2] // L.shape[-2]
        r = row // scale
        gt, mask = sample.depth_ms[f"stage{k}"], sample.mask_ms[f"stage{k}"]
        lo, hi = L.min(0).values, L.max(0).values
        covered = float(((gt >= lo) & (gt <= hi))[mask].float().mean())
        length = float((hi - lo)[mask].mean())
        x = (torch.arange(L.shape[-1]) * scale).numpy()
        ax.fill_between(x, lo[r].numpy(), hi[r].numpy(), color="C1", alpha=0.35, label="planes searched")
        ax.plot(x, gt[r].numpy(), "k-", lw=1.2, label="exact depth")
        ax.plot(x, stage.depth[0, r].numpy(), "C0--", lw=1, label="stage estimate")
        size = f"{L.shape[-2]}×{L.shape[-1]}"
        ax.set_title(
            f"stage {k}: {L.shape[0]} planes at {size}\nholds the exact depth at {100 * covered:.0f} % of pixels, "
            f"mean span {length:.0f}",
            fontsize=9,
        )
        ax.set_xlabel(f"u (image pixels), row v = {row}")
    axes[0].set_ylabel("depth (scene units)")
    axes[0].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return _save(fig, out, "coarse_to_fine")


# ---------------------------------------------------------------- where REM and the loss fit
def _box(ax, xy, text, colour):
    ax.text(*xy, text, ha="center", va="center", fontsize=8, bbox={"boxstyle": "round", "fc": colour, "ec": "0.3"})


def _arrow(ax, start, end, label=""):
    ax.annotate("", xy=end, xytext=start, arrowprops={"arrowstyle": "->", "color": "0.25", "lw": 1.2})
    if label:
        ax.text((start[0] + end[0]) / 2, (start[1] + end[1]) / 2 + 0.035, label, ha="center", fontsize=7)


def pipeline_figure(out: Path, run) -> Path:
    """One stage k and the hand-over to k + 1, labelled with the shapes of the shipped network's run."""
    sample, result = run
    first, second = result.stages[0], result.stages[1]
    _, D1, h, w = first.probability.shape
    D2 = second.hypotheses.shape[1]
    V = sample.images.shape[0]
    fig, ax = plt.subplots(figsize=(12, 3.6))
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.axis("off")
    blue, green, orange, grey = "#dbe7f7", "#dff2dd", "#fde5cc", "#eeeeee"
    _box(ax, (0.07, 0.75), f"features of {V} views\nat stage 1: H/4 × W/4\n= {h} × {w}", grey)
    _box(ax, (0.25, 0.75), f"warp onto {D1} planes\n(homography) and\nvariance → cost volume", blue)
    _box(ax, (0.43, 0.75), f"3D U-Net, softmax\nover D: probability\nP_1 {tuple(first.probability.shape)}", blue)
    _box(ax, (0.61, 0.75), f"soft-argmin\nΣ_j P_j L_j → depth\n{tuple(first.depth.shape)}", blue)
    _box(
        ax,
        (0.43, 0.28),
        f"REM: 5 × [conv 3×3, BN, ReLU]\n+ sigmoid on P_1 (detached)\n→ C {tuple(first.uncertainty.shape)}",
        green,
    )
    _box(
        ax,
        (0.67, 0.28),
        f"range d ± λ C, upsampled\nto stage 2 ({second.hypotheses.shape[-2]} × "
        f"{second.hypotheses.shape[-1]}),\n{D2} planes inside it",
        green,
    )
    _box(
        ax,
        (0.9, 0.75),
        "clamp-refined loss:\nP_1 cut to stage 2's\n[lo, hi], renormalised,\nsoft-argmin vs truth",
        orange,
    )
    _box(ax, (0.9, 0.28), "stage 2 builds its\ncost volume on these\nper-pixel planes", blue)
    _arrow(ax, (0.13, 0.75), (0.18, 0.75))
    _arrow(ax, (0.32, 0.75), (0.37, 0.75))
    _arrow(ax, (0.49, 0.75), (0.555, 0.75))
    _arrow(ax, (0.43, 0.62), (0.43, 0.4), "P_1")
    _arrow(ax, (0.545, 0.28), (0.575, 0.28))
    _arrow(ax, (0.61, 0.62), (0.64, 0.4), "depth")
    _arrow(ax, (0.77, 0.28), (0.83, 0.28))
    _arrow(ax, (0.77, 0.36), (0.85, 0.6), "lo, hi")
    _arrow(ax, (0.66, 0.8), (0.835, 0.8), "P_1, L_1")
    ax.set_title("stage 1 → stage 2 of DDRNet (stage 2 → 3 repeats it; stage 3's depth is the output)", fontsize=10)
    return _save(fig, out, "pipeline")


FIGURES = {"plane_sweep": plane_sweep_figure, "cost_slices": cost_slices_figure}
NETWORK_FIGURES = {"coarse_to_fine": coarse_to_fine_figure, "pipeline": pipeline_figure}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/figures/primer"))
    parser.add_argument("--height", type=int, default=128, help="image height (a multiple of 32)")
    parser.add_argument("--width", type=int, default=160, help="image width (a multiple of 32)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    start = time.perf_counter()
    for draw in FIGURES.values():
        print(draw(args.out, args.height, args.width))
    run = _network_run(args.height, args.width)
    for draw in NETWORK_FIGURES.values():
        print(draw(args.out, run))
    print(f"{len(FIGURES) + len(NETWORK_FIGURES)} figures in {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
