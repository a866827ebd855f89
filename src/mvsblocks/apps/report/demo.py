"""The demo (``mvsblocks demo``): an analytic scene, reconstructed, fused, evaluated and reported.

:func:`run_demo` writes, under ``DemoConfig.out``:

- ``scene/scan1``: the analytic scene in the evaluation layout (images, cams, exact depths, pair.txt);
- ``reconstruction/``: :func:`mvsblocks.apps.reconstruct.reconstruct`'s depth maps and ``fused.ply``;
- the report of :func:`mvsblocks.apps.report.write_report`: PNG maps, histograms, the cloud preview,
  ``metrics.json``, ``metrics.md`` and ``report.html``.

The depth, uncertainty and range figures come from one forward pass of the shipped DDRNet on the
reference view at the full image size; the plane sweep (no learning) runs on the same view.
"""

from __future__ import annotations

import logging
import os
import platform
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, Optional

import torch

from mvsblocks.apps.estimators import network_estimator, sweep_estimator
from mvsblocks.apps.report.analysis import cloud_row, depth_row, range_row, stage_maps
from mvsblocks.apps.report.config import DemoConfig
from mvsblocks.apps.report.writer import REPORT_FILES, ReportInputs, write_report
from mvsblocks.geometry import Cameras

__all__ = ["run_demo"]

logger = logging.getLogger(__name__)

_SCAN = "scan1"
_OWN_ENTRIES = ("scene", "reconstruction", *REPORT_FILES)
#: the DTU protocol's outlier cap (mm); the analytic rig is DTU-like, in mm
_MAX_DISTANCE = 20.0


def _prepare_folder(folder: Path, force: bool) -> None:
    if folder.exists() and not folder.is_dir():
        raise FileExistsError(f"{folder} exists and is not a folder; choose another `out`")
    if folder.is_dir() and any(folder.iterdir()):
        if not force:
            raise FileExistsError(f"{folder} exists and is not empty; pass force=True to replace the demo's files")
        others = sorted(p.name for p in folder.iterdir() if p.name not in _OWN_ENTRIES)
        if others:
            logger.info("keeping files the demo did not write in %s: %s", folder, others)
    folder.mkdir(parents=True, exist_ok=True)


def _scene(config: DemoConfig, folder: Path):
    """The sample of scene 1 of ``write_synthetic_scenes(seed)``, written in the evaluation layout.

    Rendered once for both: the layout gets every view's exact depth (as ``write_synthetic_scenes``
    writes it), and the sample's ``points`` are those depths back-projected.
    """
    from mvsblocks.geometry import depth_to_points
    from mvsblocks.io import write_eval_layout
    from mvsblocks.synthetic import Difficulty, item_seed, make_sample, render_depth

    size = {"num_views": config.views, "height": config.height, "width": config.width, "num_depth": config.planes}
    sample = make_sample(item_seed(config.seed, 0), difficulty=Difficulty(num_objects=4), with_points=False, **size)
    depth, mask = render_depth(sample.scene, sample.intrinsics, sample.extrinsics, config.height, config.width)
    values = sample.depth_values
    first, interval, last = float(values[0]), float(values[1] - values[0]), float(values[-1])
    write_eval_layout(
        folder / "scene", _SCAN, sample.images, sample.intrinsics, sample.extrinsics, [first] * config.views,
        [interval] * config.views, config.planes, depths=depth, masks=mask, overwrite=config.force,
        depth_max=[last] * config.views,
    )  # fmt: skip
    points = depth_to_points(depth.float(), sample.intrinsics, sample.extrinsics)[mask]
    return sample._replace(points=points.contiguous())


def _plane_sweep(sample) -> torch.Tensor:
    cameras = Cameras(sample.intrinsics[None], sample.extrinsics[None])
    return sweep_estimator("plane-sweep")(sample.images[None], cameras, sample.depth_values[None]).depth[0]


def _network(sample, device: torch.device):
    cameras = Cameras(sample.intrinsics[None], sample.extrinsics[None])
    out = network_estimator("synthetic", device)(sample.images[None], cameras, sample.depth_values[None]).outputs
    stages = [f"stage{k + 1}" for k in range(len(out.stages))]
    return stage_maps(out.stages, [sample.depth_ms[s] for s in stages], [sample.mask_ms[s] for s in stages])


def _reconstruct(config: DemoConfig, folder: Path, device: torch.device, progress):
    from mvsblocks.apps.reconstruct import ReconstructConfig, reconstruct
    from mvsblocks.fusion import FusionConfig
    from mvsblocks.io import read_ply

    # a pixel needs min_views consistent sources, and a view has views - 1 of them
    fusion = FusionConfig(min_views=FusionConfig().required_views(config.views - 1))
    options = ReconstructConfig(
        max_size=config.resolved_max_size, num_views=config.views, num_depth=config.planes, force=config.force,
        device=str(device), fusion=fusion,
    )  # fmt: skip
    result = reconstruct(folder / "scene" / _SCAN, folder / "reconstruction", options, progress=progress)
    return result, read_ply(result.ply), options


def _metrics(sample, depths: dict, maps: list, cloud) -> dict[str, Any]:
    interval = float(sample.depth_values[1] - sample.depth_values[0])
    thresholds = (interval, 2 * interval, 4 * interval)
    gt, mask = sample.depth_ms["stage3"], sample.mask_ms["stage3"]
    footprint = float(gt[mask].median()) / float(sample.intrinsics[0, 0, 0]) if bool(mask.any()) else 1.0
    return {
        "depth": {name: depth_row(depth, gt, mask, thresholds) for name, depth in depths.items()},
        "ranges": {f"stage{k + 1}": range_row(m) for k, m in enumerate(maps)},
        "cloud": cloud_row(
            cloud.points, sample.points, tau=interval, density=footprint / 2, max_distance=_MAX_DISTANCE
        ),
    }


def _steps(progress: Optional[Callable[..., Iterable]], names: list[str]) -> Iterable[str]:
    return progress(names, desc="demo", unit="step") if progress is not None else names


def _run_table(config: DemoConfig, state: dict, device: torch.device, timings: dict[str, float]) -> dict:
    sample, result, options = state["sample"], state["result"], state["options"]
    first, last = float(sample.depth_values[0]), float(sample.depth_values[-1])
    return {
        "scene": f"analytic, seed {config.seed}, {config.views} views of {config.height}x{config.width} px",
        "initial sweep": f"{config.planes} planes, {first:.1f} to {last:.1f} mm",
        "network": "DDRNet, shipped weights 'synthetic' (REM ranges, 3 stages)",
        "reconstruction": f"every view as reference, {config.views} views each, longest side "
        f"{config.resolved_max_size} px; fused: {result.num_points} points seen consistently by >= "
        f"{options.fusion.min_views} source views",
        "device": f"{device} ({torch.get_num_threads()} threads), torch {torch.__version__}, {platform.machine()}",
        **{f"time: {name}": f"{seconds:.1f} s" for name, seconds in timings.items()},
        "time: total (before the report)": f"{sum(timings.values()):.1f} s",
    }


def run_demo(config: Optional[DemoConfig] = None, progress: Optional[Callable[..., Iterable]] = None) -> Path:
    """Generate an analytic scene, reconstruct and fuse it, evaluate it against the exact truth, and report.

    Args:
        config: the demo's options (sizes, seed, output folder); ``None``: ``DemoConfig()``.
        progress: an optional ``tqdm``-like wrapper ``progress(iterable, desc=..., unit=...)`` for the steps
            (also handed to :func:`mvsblocks.apps.reconstruct.reconstruct` for its loop over the views).

    Returns:
        The report folder (``config.out``); the page is ``report.html`` in it.

    Raises:
        FileExistsError: ``config.out`` exists and is not empty, and ``config.force`` is False.
        ImportError: matplotlib (the ``cli`` extra) is missing.
    """
    config = config if config is not None else DemoConfig()
    folder = Path(config.out)
    _prepare_folder(folder, config.force)
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    timings: dict[str, float] = {}
    state: dict[str, Any] = {}
    names = ["scene", "plane sweep", "DDRNet", "reconstruct and fuse", "evaluate", "report"]
    for name in _steps(progress, names):
        start = time.perf_counter()
        _step(name, config, folder, device, state, progress, timings)
        timings[name] = time.perf_counter() - start
    logger.info("demo report: %s", os.path.abspath(state["page"]))
    return folder


def _step(name: str, config: DemoConfig, folder: Path, device, state: dict, progress, timings: dict) -> None:
    if name == "scene":
        state["sample"] = _scene(config, folder)
    elif name == "plane sweep":
        state["depths"] = {"plane sweep (no learning)": _plane_sweep(state["sample"])}
    elif name == "DDRNet":
        state["maps"] = _network(state["sample"], device)
        state["depths"]["DDRNet (shipped weights)"] = state["maps"][-1].depth
    elif name == "reconstruct and fuse":
        state["result"], state["cloud"], state["options"] = _reconstruct(config, folder, device, progress)
    elif name == "evaluate":
        state["metrics"] = _metrics(state["sample"], state["depths"], state["maps"], state["cloud"])
    else:
        state["page"] = _report(config, folder, device, state, timings)


def _report(config: DemoConfig, folder: Path, device, state: dict, timings: dict) -> Path:
    sample, cloud, result = state["sample"], state["cloud"], state["result"]
    inputs = ReportInputs(
        image=sample.images[0], target=sample.depth_ms["stage3"], mask=sample.mask_ms["stage3"],
        depths=state["depths"], interval=float(sample.depth_values[1] - sample.depth_values[0]),
        stages=state["maps"], points=cloud.points, colors=cloud.colors,
        intrinsics=sample.intrinsics[0], extrinsics=sample.extrinsics[0], metrics=state["metrics"],
        run=_run_table(config, state, device, timings),
        files={"fused point cloud (binary PLY)": os.path.relpath(result.ply, folder),
               "the analytic scene (evaluation layout)": f"scene/{_SCAN}"},
    )  # fmt: skip
    lead = ("An analytic scene with exact ground truth, reconstructed by the shipped DDRNet, fused into a "
            "coloured point cloud and evaluated against the exact surface.")  # fmt: skip
    return write_report(folder, inputs, overwrite=config.force, title="mvsblocks demo report", lead=lead)
