"""Figures of the block pages (docs/blocks/*.md), each drawn from library calls on analytic synthetic scenes.

    python examples/block_figures.py                       # writes docs/figures/blocks/*.png
    python examples/block_figures.py --out /tmp/figures    # elsewhere

Every figure is deterministic: the scenes are analytic (``mvsblocks.synthetic``) with fixed seeds, and the
network figures (soft-argmin, REM, ranges, clamp loss, DDRNet) share one run of the shipped
``DDRNet.pretrained("synthetic")`` weights on a held-out realistic scene. About 4 s on one CPU thread.
"""

from __future__ import annotations

import argparse
import functools
import io
import math
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import torch
from PIL import Image

from mvsblocks import (
    Cameras,
    DDRNet,
    FixedRange,
    LearnedRange,
    VarianceRange,
    clamp_refined_depth,
    cost_volume,
    homography_warp_with_mask,
)
from mvsblocks.geometry import projection_matrices
from mvsblocks.losses import refined_depths
from mvsblocks.ranges import PreviousStage, SceneRange
from mvsblocks.synthetic import horizontal_rig, make_realistic_sample, make_sample, render_plane_views

DPI = 80
SCENE_SEED = 9  # the held-out realistic scene the network figures share
SCENE_SIZE = (128, 160)


def _save(fig: plt.Figure, out: Path, name: str) -> Path:
    """Write ``name.png`` as a 256-colour palette PNG (rendered textures compress badly in full RGB)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=DPI, format="png")
    plt.close(fig)
    buffer.seek(0)
    path = out / f"{name}.png"
    Image.open(buffer).convert("RGB").quantize(256, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)
    return path


def _rgb(image: torch.Tensor):
    return image.permute(1, 2, 0).clamp(0, 1).numpy()


def _off(ax) -> None:
    ax.set_xticks([])
    ax.set_yticks([])


# ---------------------------------------------------------------- homography (Eqs. 1-2)
def homography_figure(out: Path) -> Path:
    """A slanted plane: the source warped at three fronto-parallel depths aligns where the plane has that depth."""
    H, W, focal, baseline = 96, 128, 100.0, 150.0
    K, E = horizontal_rig(2, H, W, focal=focal, baseline=baseline)
    tilt = math.radians(30.0)  # the plane z = 1000 + tan(30°) x: depth grows to the right
    views = render_plane_views(
        K, E, H, W, torch.tensor([0.0, 0.0, 1000.0]), torch.tensor([math.sin(tilt), 0.0, -math.cos(tilt)]), seed=3
    )
    P = projection_matrices(K.float(), E.float())[None]  # (1, V, 4, 4)
    planes = torch.tensor([[850.0, 1050.0, 1300.0]])
    warped, mask = homography_warp_with_mask(views.images[1][None], P[:, 1], P[:, 0], planes)
    ref, depth = views.images[0], views.depth[0]
    fig, axes = plt.subplots(2, 4, figsize=(9.6, 4.0), constrained_layout=True)
    magma = plt.get_cmap("magma").copy()
    magma.set_bad("0.5")
    axes[0, 0].imshow(_rgb(ref))
    axes[0, 0].set_title("reference view", fontsize=9)
    axes[1, 0].imshow(_rgb(views.images[1]))
    axes[1, 0].set_title(f"source view (b = {baseline:.0f} mm)", fontsize=9)
    for col, d in enumerate(planes[0].tolist(), start=1):
        sample = torch.where(mask[0, col - 1], warped[0, :, col - 1], torch.tensor(0.5).view(1, 1, 1))
        diff = (warped[0, :, col - 1] - ref).abs().mean(0).where(mask[0, col - 1], torch.tensor(float("nan")))
        axes[0, col].imshow(_rgb(sample))
        axes[0, col].set_title(f"source warped to d = {d:.0f} mm", fontsize=9)
        shown = axes[1, col].imshow(diff.numpy(), cmap=magma, vmin=0, vmax=0.4)
        axes[1, col].contour(depth.numpy(), levels=[d], colors="cyan", linewidths=1.0, linestyles="--")
        axes[1, col].set_title(f"|warped − ref|, dashed: z = {d:.0f}", fontsize=9)
    for ax in axes.flat:
        _off(ax)
    fig.colorbar(shown, ax=axes[1, 1:].tolist(), shrink=0.8, label="mean |Δ| over RGB")
    fig.suptitle(
        f"homography_warp_with_mask on a slanted plane (depth {depth.min():.0f}–{depth.max():.0f} mm, "
        f"f = {focal:.0f} px): each plane aligns where the surface has its depth; grey: mask False",
        fontsize=9,
    )
    return _save(fig, out, "homography")


# ---------------------------------------------------------------- cost volume
def _textured_pixels(image: torch.Tensor, depth: torch.Tensor, count: int = 3) -> list[tuple[int, int]]:
    """The most textured pixel (5×5 grey-level std) away from depth edges in each of ``count`` equal depth bands."""
    F = torch.nn.functional
    grey = image.mean(0, keepdim=True)[None]
    mean = F.avg_pool2d(grey, 5, 1, 2)
    std = (F.avg_pool2d(grey * grey, 5, 1, 2) - mean * mean).clamp(min=0).sqrt()[0, 0]
    z = depth[None, None]
    spread = (F.max_pool2d(z, 9, 1, 4) + F.max_pool2d(-z, 9, 1, 4))[0, 0]  # depth range in a 9×9 window
    smooth = spread < 0.03 * depth
    smooth[:6], smooth[-6:], smooth[:, :6], smooth[:, -6:] = False, False, False, False
    edges = torch.linspace(float(depth[smooth].min()), float(depth[smooth].max()), count + 1)
    pixels = []
    for band in range(count):
        inside = smooth & (depth >= edges[band]) & (depth <= edges[band + 1])
        index = int(torch.where(inside, std, torch.zeros_like(std)).flatten().argmax())
        pixels.append(divmod(index, depth.shape[1]))
    return pixels


def cost_volume_figure(out: Path) -> Path:
    """Variance cost of RGB over the 192 planes of a classic synthetic sample, at three pixels."""
    sample = make_sample(2, num_views=3, height=128, width=160, num_depth=192, with_points=False)
    cameras = Cameras(sample.intrinsics[None], sample.extrinsics[None])
    planes = sample.depth_values[None]
    with torch.no_grad():
        volume = cost_volume(sample.images[None], cameras.projection_matrices(), planes)  # (1, 3, D, H, W)
    cost = volume.mean(1)[0]  # (D, H, W)
    depth = sample.depth_ms["stage3"]
    interval = float(planes[0, 1] - planes[0, 0])
    wta = planes[0][cost.argmin(0)]
    within = float(((wta - depth).abs() <= 2 * interval).float().mean())
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.3), gridspec_kw={"width_ratios": [1, 1.5, 1.2]})
    left, middle, right = axes
    left.imshow(_rgb(sample.images[0]))
    left.set_title("reference view (3 views)", fontsize=9)
    d = planes[0].numpy()
    for index, (v, u) in enumerate(_textured_pixels(sample.images[0], depth)):
        colour = f"C{index}"
        left.plot(u, v, "o", ms=8, mfc="none", mec=colour, mew=2)
        best = float(planes[0, cost[:, v, u].argmin()])
        label = f"({u}, {v}): exact {depth[v, u]:.0f}, argmin {best:.0f}"
        middle.plot(d, cost[:, v, u].numpy(), color=colour, lw=1.2, label=label)
        middle.axvline(float(depth[v, u]), color=colour, ls="--", lw=1)
    middle.set_xlabel("depth hypothesis (mm)")
    middle.set_ylabel("variance over the 3 views")
    middle.set_title("cost at three pixels (mean over RGB); dashed: exact depth", fontsize=9)
    middle.legend(fontsize=7, title="pixel (u, v), mm", title_fontsize=7)
    vmin, vmax = float(d[0]), float(d[-1])
    shown = right.imshow(wta.numpy(), cmap="turbo", vmin=vmin, vmax=vmax)
    right.set_title(f"argmin over D: {100 * within:.0f} % within 2 planes", fontsize=9)
    fig.colorbar(shown, ax=right, shrink=0.85, label="mm")
    for ax in (left, right):
        _off(ax)
    fig.tight_layout()
    return _save(fig, out, "cost_volume")


# ---------------------------------------------------------------- the shipped network on one scene
@functools.lru_cache(maxsize=1)
def _shipped_model() -> DDRNet:
    """``DDRNet.pretrained("synthetic")``, loaded once for every figure."""
    return DDRNet.pretrained("synthetic")


def _network_config():
    """The shipped network's configuration (its ``range_scale`` sets the learned range's width)."""
    return _shipped_model().config


@functools.lru_cache(maxsize=1)
def _network_run():
    """The shipped weights on a held-out realistic scene: ``(sample, out)``."""
    sample = make_realistic_sample(SCENE_SEED, num_views=3, height=SCENE_SIZE[0], width=SCENE_SIZE[1], split="heldout")
    model = _shipped_model()
    with torch.no_grad():
        out = model(
            sample.images[None], Cameras(sample.intrinsics[None], sample.extrinsics[None]), sample.depth_values[None]
        )
    return sample, out


def _plane_index(hypotheses: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
    """``(H, W)`` fractional index of ``depth (H, W)`` among ascending per-pixel hypotheses ``(D, H, W)``.

    Linear between neighbouring planes (extrapolated beyond the ends), so it also counts planes that are not
    evenly spaced in depth, e.g. a first stage sampled uniformly in inverse depth.
    """
    upper = (hypotheses < depth[None]).sum(0).clamp(1, hypotheses.shape[0] - 1)
    below = hypotheses.gather(0, (upper - 1)[None])[0]
    above = hypotheses.gather(0, upper[None])[0]
    return (upper - 1) + (depth - below) / (above - below)


def _bar_widths(L: torch.Tensor) -> torch.Tensor:
    """Widths of bars centred on the hypotheses ``L (D,)``: 0.8 of each plane's distance to its neighbours."""
    gaps = L[1:] - L[:-1]
    return 0.8 * torch.cat([gaps[:1], torch.minimum(gaps[1:], gaps[:-1]), gaps[-1:]])


# ---------------------------------------------------------------- soft-argmin (Eq. 3)
def soft_argmin_figure(out: Path) -> Path:
    """Stage-1 probabilities of the shipped network at a confident and an ambiguous pixel."""
    sample, result = _network_run()
    stage = result.stages[0]
    probability, hypotheses = stage.probability[0], stage.hypotheses[0]  # (D, h, w)
    gt = sample.depth_ms["stage1"]
    confidence = stage.photometric_confidence[0]
    wta = hypotheses.gather(0, probability.argmax(0, keepdim=True))[0]
    gap = (probability.argmax(0).to(hypotheses.dtype) - _plane_index(hypotheses, stage.depth[0])).abs()  # planes
    confident = int(torch.where(confidence > 0.99, (stage.depth[0] - gt).abs(), torch.inf).flatten().argmin())
    ambiguous = int(torch.where(confidence < 0.5, gap, -torch.inf).flatten().argmax())
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.2), sharey=True)
    for ax, index, name in zip(axes, (confident, ambiguous), ("confident", "ambiguous")):
        v, u = divmod(index, gt.shape[1])
        p, L = probability[:, v, u], hypotheses[:, v, u]
        expected = float(stage.depth[0, v, u])
        j = int((p * torch.arange(len(p))).sum())  # the confidence's window: P_{j-1} ... P_{j+2}
        window = [i for i in range(j - 1, j + 3) if 0 <= i < len(p)]
        above = min(j + 1, len(L) - 1)
        spacing = float(L[above] - L[above - 1])  # the planes' distance at the expectation
        widths = _bar_widths(L)
        ax.bar(L.numpy(), p.numpy(), width=widths.numpy(), color="0.65", label="P_j (stage 1, D = 48)")
        ax.bar(
            L[window].numpy(),
            p[window].numpy(),
            width=widths[window].numpy(),
            color="C0",
            alpha=0.8,
            label=f"confidence mass = {float(confidence[v, u]):.2f}",
        )
        ax.axvline(expected, color="C3", lw=1.5, zorder=3, label=f"soft-argmin Σ P_j L_j = {expected:.0f}")
        ax.axvline(
            float(wta[v, u]), color="C2", lw=2, ls=":", zorder=3, label=f"winner-take-all = {float(wta[v, u]):.0f}"
        )
        ax.axvline(float(gt[v, u]), color="k", lw=1, ls="--", zorder=3, label=f"exact depth = {float(gt[v, u]):.0f}")
        ax.set_title(f"{name} pixel (u, v) = ({u}, {v}), planes {spacing:.0f} mm apart there", fontsize=9)
        ax.set_xlabel("depth hypothesis L_j (mm)")
        handles, labels = ax.get_legend_handles_labels()
        ax.legend(handles[-2:] + handles[:-2], labels[-2:] + labels[:-2], fontsize=7, loc="upper right")
        if name == "confident":  # zoom on the peak
            ax.set_xlim(expected - 8 * spacing, expected + 12 * spacing)
    axes[0].set_ylabel("probability")
    fig.tight_layout()
    return _save(fig, out, "soft_argmin")


# ---------------------------------------------------------------- REM
def rem_figure(out: Path) -> Path:
    """REM's C after stage 1 of the shipped network, beside stage 1's error."""
    sample, result = _network_run()
    stage = result.stages[0]
    gt, mask = sample.depth_ms["stage1"], sample.mask_ms["stage1"]
    error = (_plane_index(stage.hypotheses[0], stage.depth[0]) - _plane_index(stage.hypotheses[0], gt)).abs()
    C = stage.uncertainty[0]
    at_floor = float((C <= 0.5 + 1e-6).float().mean())
    fig, axes = plt.subplots(
        1, 4, figsize=(12, 2.7), gridspec_kw={"width_ratios": [1, 1.2, 1.2, 1]}, constrained_layout=True
    )
    axes[0].imshow(_rgb(sample.images[0]))
    axes[0].set_title("reference view (held-out scene)", fontsize=9)
    shown = axes[1].imshow(error.where(mask, torch.nan).numpy(), cmap="magma", vmin=0, vmax=8)
    axes[1].set_title(f"stage-1 |error|, median {float(error[mask].median()):.1f} planes", fontsize=9)
    fig.colorbar(shown, ax=axes[1], shrink=0.9, label="stage-1 planes")
    shown = axes[2].imshow(C.numpy(), cmap="viridis", vmin=0.5, vmax=1.0)
    axes[2].set_title(f"REM's C after stage 1 ({100 * at_floor:.0f} % at 0.5)", fontsize=9)
    fig.colorbar(shown, ax=axes[2], shrink=0.9, label="C")
    for ax in axes[:3]:
        _off(ax)
    bins = [0, 1, 2, 4, 8, math.inf]
    e, c = error[mask], C[mask]
    means = [float(c[(e >= lo) & (e < hi)].mean()) for lo, hi in zip(bins[:-1], bins[1:])]
    counts = [int(((e >= lo) & (e < hi)).sum()) for lo, hi in zip(bins[:-1], bins[1:])]
    labels = ["<1", "1–2", "2–4", "4–8", "≥8"]
    axes[3].bar(labels, means, color="C0")
    for x, (m, n) in enumerate(zip(means, counts)):
        axes[3].text(x, m + 0.005, f"n={n}", ha="center", fontsize=7)
    axes[3].set_ylim(0.5, 1.0)
    axes[3].set_xlabel("stage-1 error (planes)")
    axes[3].set_ylabel("mean C")
    axes[3].set_title("mean C per error bin", fontsize=9)
    return _save(fig, out, "rem")


# ---------------------------------------------------------------- next-stage ranges (Eq. 4)
def ranges_figure(out: Path) -> Path:
    """The three samplers' stage-2 ranges along one row, from the shipped network's stage 1."""
    sample, result = _network_run()
    stage = result.stages[0]
    prev = PreviousStage(stage.depth, stage.probability, stage.hypotheses, stage.uncertainty)
    scene = SceneRange.from_depth_values(sample.depth_values[None])
    size = tuple(sample.depth_ms["stage2"].shape)
    gt, mask = sample.depth_ms["stage2"], sample.mask_ms["stage2"]
    samplers = {
        "fixed (CasMVSNet)": FixedRange(32, 2.0),
        "variance (UCSNet, λ = 1.5)": VarianceRange(32, 2.0),
        "learned (REM, Eq. 4)": LearnedRange(32, 2.0, scale=_network_config().range_scale),  # the network's own
    }
    row = size[0] // 2
    u = torch.arange(size[1]).numpy()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2), sharey=True)
    for ax, (name, sampler) in zip(axes, samplers.items()):
        sample_k = sampler(prev, scene, size)
        lo, hi = sample_k.lo[0], sample_k.hi[0]
        covered = float(((gt >= lo) & (gt <= hi))[mask].float().mean())
        length = float((hi - lo)[mask].mean())
        ax.fill_between(u, lo[row].numpy(), hi[row].numpy(), color="C1", alpha=0.35, label="[lo, hi]")
        ax.plot(u, gt[row].numpy(), "k-", lw=1.2, label="exact depth (stage 2)")
        upsampled = torch.nn.functional.interpolate(stage.depth[:, None], size=size, mode="bilinear")[0, 0]
        ax.plot(u, upsampled[row].numpy(), "C0--", lw=1, label="stage-1 depth, upsampled")
        ax.set_title(f"{name}\ncovers {100 * covered:.0f} % of pixels, mean length {length:.0f} mm", fontsize=9)
        ax.set_xlabel(f"u (stage-2 pixels, row v = {row})")
    axes[0].set_ylabel("depth (mm)")
    axes[0].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return _save(fig, out, "ranges")


# ---------------------------------------------------------------- clamp-refined depth (Eqs. 5-7)
def _window(L: torch.Tensor, lo: float, hi: float, temperature: float) -> torch.Tensor:
    """The soft clamp's sigmoid window, written out: ``σ((L − lo) / τ) σ((hi − L) / τ)``, τ = temperature × spacing."""
    tau = temperature * float(L[-1] - L[0]) / (len(L) - 1)
    return torch.sigmoid((L - lo) / tau) * torch.sigmoid((hi - L) / tau)


def clamp_loss_figure(out: Path) -> Path:
    """One stage-1 pixel whose next range cuts off part of the probability: original, hard, soft."""
    sample, result = _network_run()
    stage, following = result.stages[0], result.stages[1]  # stage 2 carries the range stage 1 proposed
    probability, hypotheses = stage.probability[0], stage.hypotheses[0]
    lo_map, hi_map = following.range_lo[0], following.range_hi[0]  # at stage 1's resolution
    refined = refined_depths(result)[0][0]
    inside = (hypotheses >= lo_map) & (hypotheses <= hi_map)
    kept = (probability * inside).sum(0)
    gt = sample.depth_ms["stage1"]
    covers = (gt >= lo_map) & (gt <= hi_map)
    # the official clamp's float32 rounding, (L - hi) + hi != L, drops a few in-range planes at some pixels:
    # keep to pixels where the library's refined depth is this figure's own average over lo <= L <= hi
    own = (probability * inside * hypotheses).sum(0) / kept.clamp_min(1e-30)
    covers &= (own - refined).abs() < 1e-3 * (hi_map - lo_map)
    # the pixel whose refined depth gains most on the soft-argmin, among those whose range holds the truth
    gain = (stage.depth[0] - gt).abs() - (refined - gt).abs()
    v, u = divmod(int(torch.where(covers, gain, -torch.inf).flatten().argmax()), gt.shape[1])
    p, L = probability[:, v, u], hypotheses[:, v, u]
    lo, hi = float(lo_map[v, u]), float(hi_map[v, u])
    temperature = 1.0
    args = (
        stage.probability[:, :, v : v + 1, u : u + 1],
        stage.hypotheses[:, :, v : v + 1, u : u + 1],
        following.range_lo[:, v : v + 1, u : u + 1],
        following.range_hi[:, v : v + 1, u : u + 1],
    )
    hard = float(clamp_refined_depth(*args))
    soft = float(clamp_refined_depth(*args, soft_temperature=temperature))
    hard_p = p * inside[:, v, u]
    soft_w = _window(L, lo, hi, temperature)
    soft_p = p * soft_w
    clamped = L.clamp(lo, hi)  # what Eqs. 5-7 average (the official clamp); the library computes the same
    assert abs(float((hard_p / hard_p.sum() * clamped).sum()) - hard) < 1e-2 * (hi - lo)
    assert abs(float((soft_p / soft_p.sum() * clamped).sum()) - soft) < 1e-2 * (hi - lo)
    widths = _bar_widths(L).numpy()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2), sharex=True)
    panels = [
        (p, "stage-1 probability and the next range", float(stage.depth[0, v, u]), "soft-argmin"),
        (hard_p / hard_p.sum(), "hard clamp (official), renormalised", hard, "refined"),
        (soft_p / soft_p.sum(), f"soft window, τ = {temperature:g} spacing, renormalised", soft, "refined"),
    ]
    for ax, (values, title, depth, name) in zip(axes, panels):
        ax.axvspan(lo, hi, color="C1", alpha=0.2, label=f"[lo, hi] = [{lo:.0f}, {hi:.0f}]")
        ax.bar(L.numpy(), values.numpy(), width=widths, color="C0")
        ax.axvline(depth, color="C3", lw=1.5, zorder=3, label=f"{name} = {depth:.0f}")
        ax.axvline(float(gt[v, u]), color="k", ls="--", lw=1, zorder=3, label=f"exact = {float(gt[v, u]):.0f}")
        ax.set_ylim(0, 1.5 * float(values.max()))
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("depth hypothesis (mm)")
        ax.legend(fontsize=7, loc="upper left")
    twin = axes[2].twinx()
    twin.plot(L.numpy(), soft_w.numpy(), "C1-", lw=1)
    twin.set_ylim(0, 1.05)
    twin.set_ylabel("window weight", color="C1")
    axes[0].set_ylabel("probability")
    fig.suptitle(
        f"pixel (u, v) = ({u}, {v}) of stage 1: [lo, hi] keeps {100 * float(kept[v, u]):.0f} % of the mass", fontsize=9
    )
    fig.tight_layout()
    return _save(fig, out, "clamp_loss")


# ---------------------------------------------------------------- DDRNet (Fig. 2)
def ddrnet_figure(out: Path) -> Path:
    """The three stages' depth maps and errors of the shipped weights on one held-out scene."""
    sample, result = _network_run()
    gt, mask = sample.depth_ms["stage3"], sample.mask_ms["stage3"]
    vmin, vmax = float(gt[mask].min()), float(gt[mask].max())
    fig, axes = plt.subplots(2, 4, figsize=(11, 4.4), constrained_layout=True)
    axes[0, 0].imshow(_rgb(sample.images[0]))
    axes[0, 0].set_title("reference view (1 of 3)", fontsize=9)
    shown = axes[1, 0].imshow(gt.where(mask, torch.nan).numpy(), cmap="turbo", vmin=vmin, vmax=vmax)
    axes[1, 0].set_title("exact depth", fontsize=9)
    for k, stage in enumerate(result.stages):
        key = f"stage{k + 1}"
        gt_k, mask_k = sample.depth_ms[key], sample.mask_ms[key]
        relative = ((stage.depth[0] - gt_k).abs() / gt_k).where(mask_k, torch.nan)
        h, w = gt_k.shape
        axes[0, k + 1].imshow(stage.depth[0].numpy(), cmap="turbo", vmin=vmin, vmax=vmax)
        axes[0, k + 1].set_title(f"stage {k + 1}: {w}×{h}, D = {stage.hypotheses.shape[1]}", fontsize=9)
        err = axes[1, k + 1].imshow(100 * relative.numpy(), cmap="magma", vmin=0, vmax=20)
        axes[1, k + 1].set_title(
            f"|error|: mean {100 * float(relative[mask_k].mean()):.1f} %, "
            f"median {100 * float(relative[mask_k].median()):.1f} %",
            fontsize=9,
        )
    for ax in axes.flat:
        _off(ax)
    fig.colorbar(shown, ax=axes[0, :].tolist(), shrink=0.85, label="depth (mm)")
    fig.colorbar(err, ax=axes[1, 1:].tolist(), shrink=0.85, label="% of the depth")
    return _save(fig, out, "ddrnet")


FIGURES = {
    "homography": homography_figure,
    "cost_volume": cost_volume_figure,
    "soft_argmin": soft_argmin_figure,
    "rem": rem_figure,
    "ranges": ranges_figure,
    "clamp_loss": clamp_loss_figure,
    "ddrnet": ddrnet_figure,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/figures/blocks"))
    parser.add_argument("--only", nargs="*", choices=sorted(FIGURES), help="draw only these figures")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    for name in args.only or FIGURES:
        path = FIGURES[name](args.out)
        print(f"{path} ({path.stat().st_size / 1024:.0f} KiB)")
    print(f"{time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
