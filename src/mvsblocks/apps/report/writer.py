"""Write a report folder from arrays: PNG maps, histograms, a cloud preview, ``metrics.json/.md``, ``report.html``.

:func:`write_report` knows nothing about how the arrays were made (the demo, a user's own run): it takes
a :class:`ReportInputs` and writes the files of :data:`REPORT_FILES` into one folder.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple, Optional

import numpy as np
import torch

from mvsblocks.apps.report import figures
from mvsblocks.apps.report.analysis import StageMaps, json_ready
from mvsblocks.apps.report.page import Figure, render_page
from mvsblocks.apps.report.preview import orbit_extrinsics, render_points
from mvsblocks.apps.report.tables import markdown, metric_tables
from mvsblocks.geometry import scale_intrinsics

__all__ = ["REPORT_FILES", "ReportInputs", "write_report"]

logger = logging.getLogger(__name__)

#: every file :func:`write_report` may write, relative to the folder
REPORT_FILES = (
    "depth.png", "errors.png", "uncertainty.png", "range_length.png", "range_histogram.png", "cloud.png",
    "metrics.json", "metrics.md", "report.html",
)  # fmt: skip
_ORBIT_DEGREES = 30.0
_ORBIT_ZOOM = 0.8
_PREVIEW_SCALE = 2  # the preview is rendered at twice the image size, each point a (2 * 2 + 1)^2 splat


class ReportInputs(NamedTuple):
    """Everything a report shows, as arrays and plain dicts.

    Attributes:
        image: the reference image ``(3, H, W)`` in ``[0, 1]``.
        target: its exact depth ``(H, W)``.
        mask: where ``target`` is valid ``(H, W)``.
        depths: ``{method: (H, W) depth}`` of the reference view.
        interval: the sweep's plane spacing (scene units), the unit of the error maps.
        stages: the network's :class:`~mvsblocks.apps.report.analysis.StageMaps`, coarse to fine.
        points: the fused cloud ``(N, 3)``, or ``None``.
        colors: its uint8 colours ``(N, 3)``, or ``None``.
        intrinsics: ``K (3, 3)`` of the preview camera at ``(H, W)``.
        extrinsics: world→camera ``(4, 4)`` of the preview camera.
        metrics: ``{"depth", "ranges", "cloud"}`` rows (see :mod:`mvsblocks.apps.report.tables`).
        run: what was run, ``{label: value}`` (also written to ``metrics.json`` as ``"run"``).
        files: ``{label: path relative to the folder}`` of other outputs to link (e.g. the PLY), or ``None``.
    """

    image: torch.Tensor
    target: torch.Tensor
    mask: torch.Tensor
    depths: Mapping[str, torch.Tensor]
    interval: float
    stages: Sequence[StageMaps]
    points: Optional[torch.Tensor]
    colors: Optional[torch.Tensor]
    intrinsics: torch.Tensor
    extrinsics: torch.Tensor
    metrics: Mapping[str, Any]
    run: Mapping[str, Any]
    files: Optional[Mapping[str, str]] = None


def _stage_figures(folder: Path, inputs: ReportInputs) -> list[Figure]:
    shown = []
    with_c = [(k, s) for k, s in enumerate(inputs.stages) if s.uncertainty is not None]
    if with_c:
        maps = [s.uncertainty for _, s in with_c]
        titles = [f"stage {k + 1}: C ({s.uncertainty.shape[-2]}x{s.uncertainty.shape[-1]})" for k, s in with_c]
        figures.save_stage_maps(folder / "uncertainty.png", maps, titles, cmap="inferno", label="C")
        text = ("The REM output C of each stage that has one: the half-width of the next stage's range "
                "is proportional to C, so bright pixels get a wider range (depth edges, weak texture).")  # fmt: skip
        shown.append(Figure("uncertainty.png", "Uncertainty (REM)", text))
    if inputs.stages:
        lengths = [torch.where(s.mask, s.hi - s.lo, torch.full_like(s.lo, float("nan"))) for s in inputs.stages]
        titles = [f"stage {k + 1}: hi - lo ({s.lo.shape[-2]}x{s.lo.shape[-1]})" for k, s in enumerate(inputs.stages)]
        figures.save_stage_maps(folder / "range_length.png", lengths, titles, cmap="cividis", label="mm")
        text = ("The length hi - lo of the depth range each stage searched, at the stage's resolution; stage 1 "
                "sweeps the scene's whole range, later stages search the range the REM predicted.")  # fmt: skip
        shown.append(Figure("range_length.png", "Range length per stage", text))
        shown.append(_histogram(folder, inputs))
    return shown


def _histogram(folder: Path, inputs: ReportInputs) -> Figure:
    ranges = inputs.metrics.get("ranges", {})
    lengths, labels = [], []
    for k, s in enumerate(inputs.stages):
        row = ranges.get(f"stage{k + 1}", {})
        coverage = row.get("coverage")
        lengths.append((s.hi - s.lo)[s.mask])
        cover = "n/a" if coverage is None else f"{100 * coverage:.1f}%"
        labels.append(f"stage {k + 1}: coverage {cover}, median {row.get('median_length', float('nan')):.2f} mm")
    figures.save_range_histograms(folder / "range_histogram.png", lengths, labels)
    text = ("Distribution of the range length hi - lo over the valid pixels of each stage (the paper's figure "
            "on dynamic ranges); the legend gives the coverage, the share of pixels whose true depth lies in "
            "[lo, hi].")  # fmt: skip
    return Figure("range_histogram.png", "Range lengths and coverage", text)


def _cloud_figure(folder: Path, inputs: ReportInputs) -> Optional[Figure]:
    if inputs.points is None or inputs.colors is None or inputs.points.shape[0] == 0:
        return None
    height, width = (_PREVIEW_SCALE * n for n in inputs.target.shape[-2:])
    K = scale_intrinsics(inputs.intrinsics.double(), _PREVIEW_SCALE, mode="resize")
    wide = K.clone()
    wide[:2, :2] *= _ORBIT_ZOOM  # the orbited view zooms out a little, so the turned scene stays in frame
    center = inputs.points.double().median(dim=0).values
    views = [
        render_points(inputs.points, inputs.colors, camera, orbit_extrinsics(inputs.extrinsics, center, degrees),
                      height, width, radius=_PREVIEW_SCALE)
        for camera, degrees in ((K, 0.0), (wide, _ORBIT_DEGREES))
    ]  # fmt: skip
    gap = np.full((height, 12, 3), 255, dtype=np.uint8)
    figures.save_image(folder / "cloud.png", np.concatenate([views[0], gap, views[1]], axis=1))
    text = (f"The fused cloud ({inputs.points.shape[0]} points) splatted with a z-buffer, seen by the reference "
            f"camera (left) and by that camera orbited {_ORBIT_DEGREES:.0f} degrees about the cloud's centre "
            "and zoomed out (right); farther points are drawn darker.")  # fmt: skip
    return Figure("cloud.png", "Fused point cloud", text)


def _figures(folder: Path, inputs: ReportInputs) -> list[Figure]:
    figures.save_depth_figure(folder / "depth.png", inputs.image, inputs.target, inputs.mask, inputs.depths)
    figures.save_error_figure(folder / "errors.png", inputs.target, inputs.mask, inputs.depths, inputs.interval)
    shown = [
        Figure("depth.png", "Depth of the reference view",
               "The reference image, its exact depth and each method's estimate on the same colour scale (mm)."),
        Figure("errors.png", "Depth errors",
               f"Absolute depth error in units of the sweep interval ({inputs.interval:.2f} mm), clipped at 4."),
    ]  # fmt: skip
    shown += _stage_figures(folder, inputs)
    cloud = _cloud_figure(folder, inputs)
    return shown + ([cloud] if cloud is not None else [])


def _check_inputs(inputs: ReportInputs) -> None:
    if inputs.image.dim() != 3 or inputs.image.shape[0] != 3:
        raise ValueError(f"`image` must have shape (3, H, W), got {tuple(inputs.image.shape)}")
    size = tuple(inputs.image.shape[-2:])
    for name, value in (("target", inputs.target), ("mask", inputs.mask), *inputs.depths.items()):
        if tuple(value.shape) != size:
            raise ValueError(f"`{name}` must have shape {size} like `image`, got {tuple(value.shape)}")
    if not inputs.depths:
        raise ValueError("`depths` must hold at least one method's depth map")


def write_report(
    folder: Any, inputs: ReportInputs, *, overwrite: bool = False, title: str = "mvsblocks report", lead: str = ""
) -> Path:
    """Write the report of ``inputs`` into ``folder`` (created if missing) and return ``folder/report.html``.

    Args:
        folder: the report folder.
        inputs: the arrays and metrics to show.
        overwrite: replace report files (:data:`REPORT_FILES`) already in the folder; other files are
            never touched.
        title: the page's title (also the heading of ``metrics.md``).
        lead: one sentence under the title.

    Raises:
        FileExistsError: a report file exists and ``overwrite`` is False (nothing is written).
        ValueError: inconsistent shapes.
        ImportError: matplotlib is not installed.
    """
    _check_inputs(inputs)
    folder = Path(folder)
    existing = [folder / name for name in REPORT_FILES if (folder / name).exists()]
    if existing and not overwrite:
        raise FileExistsError(f"{existing[0]} already exists; pass overwrite=True to replace the report")
    folder.mkdir(parents=True, exist_ok=True)
    shown = _figures(folder, inputs)
    metrics = json_ready({"run": dict(inputs.run), **inputs.metrics})
    (folder / "metrics.json").write_text(json.dumps(metrics, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    tables = metric_tables(metrics)
    text = "\n\n".join(f"### {t.title}\n\n{markdown(t)}" for t in tables)
    (folder / "metrics.md").write_text(f"# {title}: metrics\n\n{text}\n", encoding="utf-8")
    files = {**(inputs.files or {}), "all metrics (JSON)": "metrics.json", "metric tables (Markdown)": "metrics.md"}
    page = render_page(title, inputs.run, tables, shown, files, lead=lead)
    path = folder / "report.html"
    path.write_text(page, encoding="utf-8")
    logger.info("report written to %s", path)
    return path
