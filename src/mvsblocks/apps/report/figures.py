"""The report's figures as PNG files (matplotlib with the Agg backend, imported only when drawing).

Each function draws one figure into ``path`` and returns it; maps are ``(H, W)`` tensors or arrays,
and pixels outside ``mask`` are left blank (transparent), so only what the ground truth covers is shown.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Optional

import numpy as np

__all__ = ["save_depth_figure", "save_error_figure", "save_image", "save_range_histograms", "save_stage_maps"]

_DPI = 100


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as error:
        raise ImportError("the demo report draws with matplotlib: pip install 'mvsblocks[cli]'") from error
    return plt


def _numpy(value: Any) -> np.ndarray:
    return value.detach().float().cpu().numpy() if hasattr(value, "detach") else np.asarray(value, dtype=np.float32)


def _masked(value: Any, mask: Any) -> np.ndarray:
    array = _numpy(value).astype(np.float32, copy=True)
    array[~_numpy(mask).astype(bool)] = np.nan
    return array


def _grid(plt, count: int, columns: int, size: float = 3.3):
    rows = -(-count // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(size * columns, size * 0.85 * rows), squeeze=False)
    for ax in axes.flat:
        ax.set_axis_off()
    return fig, list(axes.flat)


def _finish(plt, fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI, bbox_inches="tight", pad_inches=0.1)
    plt.close(fig)
    return path


def save_image(path: Path, image: np.ndarray) -> Path:
    """Write an ``(H, W, 3)`` uint8 image as a PNG."""
    plt = _pyplot()
    plt.imsave(path, np.ascontiguousarray(image), format="png")
    return Path(path)


def save_depth_figure(path: Path, image: Any, target: Any, mask: Any, depths: Mapping[str, Any]) -> Path:
    """The reference image, the ground-truth depth and every estimate on one colour scale.

    Args:
        path: the PNG to write.
        image: the reference image ``(3, H, W)`` in ``[0, 1]``.
        target: ground-truth depth ``(H, W)``.
        mask: where it is valid.
        depths: ``{name: (H, W) depth}``.
    """
    plt = _pyplot()
    gt = _masked(target, mask)
    lo, hi = (float(np.nanmin(gt)), float(np.nanmax(gt))) if np.isfinite(gt).any() else (0.0, 1.0)
    fig, axes = _grid(plt, 2 + len(depths), min(4, 2 + len(depths)))
    axes[0].imshow(np.clip(np.transpose(_numpy(image), (1, 2, 0)), 0, 1))
    axes[0].set_title("reference view\n", fontsize=10)
    panels = {"ground truth": gt, **{name: _masked(d, mask) for name, d in depths.items()}}
    for ax, (name, depth) in zip(axes[1:], panels.items()):
        shown = ax.imshow(depth, vmin=lo, vmax=hi, cmap="viridis")
        ax.set_title(f"{name}\n(mm)", fontsize=10)
        fig.colorbar(shown, ax=ax, fraction=0.046, pad=0.02)
    return _finish(plt, fig, path)


def save_error_figure(path: Path, target: Any, mask: Any, depths: Mapping[str, Any], interval: float) -> Path:
    """``|depth - gt|`` of every estimate in units of the sweep interval, clipped at 4 intervals."""
    plt = _pyplot()
    gt = _masked(target, mask)
    fig, axes = _grid(plt, len(depths), min(4, max(len(depths), 1)), size=4.0)
    for ax, (name, depth) in zip(axes, depths.items()):
        error = np.abs(_numpy(depth) - gt) / interval
        error[~np.isfinite(_numpy(depth)) & np.isfinite(gt)] = 4.0  # a non-finite estimate is an error
        shown = ax.imshow(error, vmin=0, vmax=4, cmap="magma")
        ax.set_title(f"{name}\n|error| / {interval:.2f} mm interval", fontsize=10)
        fig.colorbar(shown, ax=ax, fraction=0.046, pad=0.02)
    return _finish(plt, fig, path)


def save_stage_maps(
    path: Path, maps: Sequence[Any], titles: Sequence[str], *, cmap: str, label: str,
    limits: Optional[tuple[float, float]] = None,
) -> Path:  # fmt: skip
    """One panel per map (e.g. a stage's uncertainty or range length), each with its colour bar.

    Args:
        path: the PNG to write.
        maps: ``(H_k, W_k)`` maps (NaN where not shown); they may differ in size.
        titles: one title per map.
        cmap: matplotlib colour map.
        label: the colour bar's label.
        limits: a shared ``(vmin, vmax)``, or ``None`` for each map's own range.
    """
    plt = _pyplot()
    fig, axes = _grid(plt, len(maps), max(len(maps), 1), size=4.0)
    for ax, values, title in zip(axes, maps, titles):
        vmin, vmax = limits if limits is not None else (None, None)
        shown = ax.imshow(_numpy(values), cmap=cmap, vmin=vmin, vmax=vmax)
        ax.set_title(title)
        fig.colorbar(shown, ax=ax, fraction=0.046, pad=0.02, label=label)
    return _finish(plt, fig, path)


def save_range_histograms(path: Path, lengths: Sequence[Any], labels: Sequence[str]) -> Path:
    """Histograms of the range length ``hi - lo`` of each stage over the valid pixels (log-spaced bins).

    Args:
        path: the PNG to write.
        lengths: one 1-D array of lengths (scene units) per stage.
        labels: the legend entry of each stage (e.g. with its coverage).
    """
    plt = _pyplot()
    from matplotlib import ticker

    arrays = [_numpy(x).ravel() for x in lengths]
    arrays = [x[np.isfinite(x) & (x > 0)] for x in arrays]
    found = [x for x in arrays if x.size]
    low = min(float(x.min()) for x in found) if found else 0.1
    high = max(float(x.max()) for x in found) if found else 1.0
    bins = np.geomspace(low / 1.2, high * 1.2, 60)
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (values, label) in enumerate(zip(arrays, labels)):
        weights = np.full(values.size, 100.0 / max(values.size, 1))
        ax.hist(values, bins=bins, weights=weights, alpha=0.6, label=label, color=colors[i % len(colors)])
    ax.set_xscale("log")
    ticks = [t for t in (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000) if bins[0] <= t <= bins[-1]]
    ax.set_xticks(ticks)
    ax.xaxis.set_major_formatter(ticker.FuncFormatter(lambda x, _: f"{x:g}"))
    ax.xaxis.set_minor_formatter(ticker.NullFormatter())
    ax.set_xlabel("range length hi - lo (mm, log scale)")
    ax.set_ylabel("pixels of the stage (%)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), fontsize=9, frameon=False)
    ax.grid(alpha=0.3)
    return _finish(plt, fig, path)
