"""Run the evaluation panel: every method on held-out realistic scenes, per condition, into JSON and tables.

For each condition of :data:`~mvsblocks.synthetic.CONDITIONS` the panel draws ``scenes`` samples
(:class:`~mvsblocks.synthetic.RealisticMVSDataset`, held-out textures by default, seeds that
training never uses) and scores every method on the reference view's full-resolution depth:

- ``relative_mae``: mean ``|d - gt| / gt``;
- ``bad_1`` / ``bad_2``: share of pixels whose error exceeds 1 / 2 pixels of reprojection
  (:func:`~mvsblocks.metrics.reprojection_tolerance`: one pixel of disparity for a stereo pair), i.e.
  the bad-pixel rates at τ and 2τ;
- networks only, ``stage1_coverage`` / ``stage2_coverage``: the share of pixels whose range for the
  next stage contains the truth, and ``stage1_length`` / ``stage2_length`` its mean length over the
  true depth.

Scenes weigh equally: each metric is the mean of the per-scene values.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Callable, Optional

import torch
from torch.utils.data import default_collate

from mvsblocks.apps.estimators import DepthEstimate, DepthEstimator, network_estimator, sweep_estimator
from mvsblocks.apps.panel.config import PanelConfig
from mvsblocks.apps.weights import resolve_device
from mvsblocks.io import atomic_file
from mvsblocks.metrics import range_stats, reprojection_tolerance, tolerance_errors
from mvsblocks.settings import to_plain
from mvsblocks.synthetic import CONDITIONS, RealisticMVSDataset, SyntheticSample, item_seed, sample_to_casmvsnet

__all__ = [
    "METRICS",
    "estimate",
    "load_methods",
    "merge_reports",
    "panel_datasets",
    "panel_table",
    "run_panel",
    "scene_metrics",
]

#: metric -> (label, unit scale for tables)
METRICS = {
    "relative_mae": ("MAE (% of depth)", 100.0),
    "bad_1": ("bad @ τ = 1 px (%)", 100.0),
    "bad_2": ("bad @ 2τ (%)", 100.0),
    "stage1_coverage": ("stage-1 range coverage (%)", 100.0),
    "stage2_coverage": ("stage-2 range coverage (%)", 100.0),
    "stage1_length": ("stage-1 range length (% of depth)", 100.0),
    "stage2_length": ("stage-2 range length (% of depth)", 100.0),
}


def load_methods(weights: tuple[str, ...], baselines: tuple[str, ...], device: torch.device) -> list[DepthEstimator]:
    """The networks (shipped names, else checkpoint files) and the named sweeps, in the given order.

    Example:
        >>> [m.name for m in load_methods(("synthetic",), ("plane-sweep",), torch.device("cpu"))]
        ['DDRNet synthetic', 'plane-sweep']
    """
    networks = [network_estimator(name, device) for name in weights]
    return networks + [sweep_estimator(name, device) for name in baselines]


def estimate(method: DepthEstimator, batch: dict[str, Any]) -> DepthEstimate:
    """The estimate of one CasMVSNet batch of size 1 (``imgs``, ``proj_matrices``, ``depth_values``)."""
    return method(batch["imgs"], batch["proj_matrices"], batch["depth_values"])


def panel_datasets(config: PanelConfig) -> dict[str, RealisticMVSDataset]:
    """One dataset per condition; condition ``k`` has seed ``item_seed(config.seed, k)``."""
    out = {}
    for name in config.conditions:
        index = tuple(CONDITIONS).index(name)
        out[name] = RealisticMVSDataset(
            config.scenes,
            seed=item_seed(config.seed, index),
            split=config.split,
            num_views=2 if name == "stereo" else config.views,
            height=config.height,
            width=config.width,
            num_depth=config.num_depth,
            realism=CONDITIONS[name],
        )
    return out


def _range_metrics(outputs: Any, batch: dict[str, Any]) -> dict[str, float]:
    metrics = {}
    for stage, following in (("stage1", "stage2"), ("stage2", "stage3")):
        # the range stage k proposed is carried by stage k + 1, at stage k's resolution
        lo, hi = outputs[following]["range_lo"].float().cpu(), outputs[following]["range_hi"].float().cpu()
        gt, mask = batch["depth"][stage], batch["mask"][stage].bool()
        stats = range_stats(lo, hi, gt, mask)
        valid = mask & (gt > 0)
        length = ((hi - lo) / gt.clamp_min(1e-12))[valid]
        metrics[f"{stage}_coverage"] = stats.coverage
        metrics[f"{stage}_length"] = float(length.double().mean()) if length.numel() else 0.0
    return metrics


def scene_metrics(depth: torch.Tensor, batch: dict[str, Any], tolerance: torch.Tensor) -> dict[str, float]:
    """``relative_mae``, ``mae`` and ``bad_1``/``bad_2`` of ``depth (1, H, W)`` on one batch of size 1.

    ``tolerance (H, W)`` is τ, e.g. :func:`~mvsblocks.metrics.reprojection_tolerance` of the true depth.
    """
    gt, mask = batch["depth"]["stage3"][0], batch["mask"]["stage3"][0].bool()
    errors = tolerance_errors(depth[0], gt, mask, tolerance, (1.0, 2.0))
    return {"relative_mae": errors.relative_mae, "mae": errors.mae, "bad_1": errors.bad[0], "bad_2": errors.bad[1]}


def _mean(records: list[dict[str, float]]) -> dict[str, float]:
    keys = records[0].keys()
    return {key: sum(r[key] for r in records) / len(records) for key in keys}


def _scene_records(methods: list[DepthEstimator], sample: SyntheticSample) -> dict[str, dict[str, float]]:
    """Every method's metrics on one scene (τ is computed once per scene)."""
    batch = default_collate([sample_to_casmvsnet(sample)])
    tolerance = reprojection_tolerance(batch["depth"]["stage3"][0], sample.intrinsics, sample.extrinsics)
    records = {}
    for method in methods:
        out = estimate(method, batch)
        records[method.name] = scene_metrics(out.depth, batch, tolerance)
        if out.outputs is not None:
            records[method.name].update(_range_metrics(out.outputs, batch))
    return records


def run_panel(config: PanelConfig, progress: Optional[Callable[..., Iterable]] = None) -> dict[str, Any]:
    """Evaluate every method on every condition; write ``config.out`` (JSON) when set.

    Args:
        config: the :class:`~mvsblocks.apps.panel.PanelConfig`.
        progress: optional ``tqdm``-like wrapper (``progress(iterable, total=, desc=)``).

    Returns:
        ``{"config": ..., "methods": [...], "conditions": {condition: {method: {metric: mean}}},
        "duration_s": ...}``.

    Example:
        >>> out = run_panel(PanelConfig(weights=(), baselines=("plane-sweep",), conditions=("stereo",),
        ...                             scenes=1, height=64, width=96))
        >>> 0.0 <= out["conditions"]["stereo"]["plane-sweep"]["bad_1"] <= 1.0
        True
    """
    if config.out is not None:  # refuse an existing file before the long work
        if Path(config.out).is_dir():
            raise IsADirectoryError(f"`out` must be a file, got the folder {config.out}")
        if Path(config.out).exists() and not config.force:
            raise FileExistsError(f"{config.out} exists; pass force=True (--force) to replace it (`out`)")
    started = time.perf_counter()
    device = resolve_device(config.device)
    methods = load_methods(config.weights, config.baselines, device)
    datasets = panel_datasets(config)
    scenes = [(name, index) for name, data in datasets.items() for index in range(len(data))]
    records: dict[str, dict[str, list]] = {name: {m.name: [] for m in methods} for name in datasets}
    for name, index in progress(scenes, total=len(scenes), desc="panel") if progress else scenes:
        for method, record in _scene_records(methods, datasets[name].sample(index, with_points=False)).items():
            records[name][method].append(record)
    results = {name: {m: _mean(r) for m, r in per_method.items()} for name, per_method in records.items()}
    report = {
        "config": to_plain(config),
        "methods": [m.name for m in methods],
        "conditions": results,
        "duration_s": round(time.perf_counter() - started, 1),
    }
    if config.out is not None:
        with atomic_file(config.out, overwrite=config.force) as path:
            path.write_text(json.dumps(report, indent=1) + "\n")
    return report


_SCENE_KEYS = ("conditions", "scenes", "seed", "split", "height", "width", "views", "num_depth")


def merge_reports(*reports: dict[str, Any]) -> dict[str, Any]:
    """One report from panel runs on the same scenes with different methods (e.g. baselines, then networks).

    Raises:
        ValueError: the runs differ in a setting that picks the scenes (``_SCENE_KEYS``), or share a method.

    Example:
        >>> a = {"config": {"seed": 1}, "methods": ["x"], "conditions": {"stereo": {"x": {"bad_1": 0.5}}}}
        >>> b = {"config": {"seed": 1}, "methods": ["y"], "conditions": {"stereo": {"y": {"bad_1": 0.25}}}}
        >>> merge_reports(a, b)["methods"]
        ['x', 'y']
    """
    if not reports:
        raise ValueError("`reports` must hold at least one panel report")
    first = reports[0]
    merged = {"config": dict(first["config"]), "methods": [], "conditions": {c: {} for c in first["conditions"]}}
    for report in reports:
        for key in _SCENE_KEYS:
            if report["config"].get(key) != first["config"].get(key):
                raise ValueError(
                    f"panel reports differ in `{key}`: {first['config'].get(key)!r} vs "
                    f"{report['config'].get(key)!r}; they were not run on the same scenes"
                )
        if set(report["conditions"]) != set(first["conditions"]):
            raise ValueError("panel reports cover different conditions")
        for method in report["methods"]:
            if method in merged["methods"]:
                raise ValueError(f"method {method!r} is in more than one panel report")
            merged["methods"].append(method)
            for condition, results in report["conditions"].items():
                merged["conditions"][condition][method] = results[method]
    merged["config"]["weights"] = [w for r in reports for w in r["config"].get("weights", [])]
    merged["config"]["baselines"] = [b for r in reports for b in r["config"].get("baselines", [])]
    merged["duration_s"] = sum(r.get("duration_s", 0.0) for r in reports)
    return merged


def panel_table(report: dict[str, Any], metric: str = "bad_1") -> str:
    """A Markdown table of ``metric`` (rows: conditions, columns: methods; best per row in bold).

    Lower is better except for coverage. Methods without the metric (baselines for coverage) are left out;
    with none left the table is the empty string.
    """
    if metric not in METRICS:
        raise ValueError(f"`metric` must be one of {tuple(METRICS)}, got {metric!r}")
    label, scale = METRICS[metric]
    methods = [m for m in report["methods"] if all(metric in r[m] for r in report["conditions"].values())]
    if not methods:
        return ""  # e.g. range coverage of a report of classical methods only
    rows = [f"| condition ({label}) | " + " | ".join(methods) + " |", "| --- |" + " --- |" * len(methods)]
    higher_better = metric.endswith("coverage")
    for condition, results in report["conditions"].items():
        values = [results[m][metric] * scale for m in methods]
        best = max(values) if higher_better else min(values)
        cells = [f"**{v:.1f}**" if v == best and len(values) > 1 else f"{v:.1f}" for v in values]
        rows.append(f"| {condition} | " + " | ".join(cells) + " |")
    return "\n".join(rows) + "\n"
