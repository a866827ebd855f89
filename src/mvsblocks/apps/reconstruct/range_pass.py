"""The range pass of a reconstruction: one :class:`~mvsblocks.apps.reconstruct.depth_range.ViewRange` per view.

Before the depth maps, each view gets its range (rules in :mod:`~mvsblocks.apps.reconstruct.depth_range`):
``depth_range`` when given; an evaluation-layout scan's own cams otherwise; for a COLMAP model the
sparse range, widened by a low-resolution probe of the depth estimator where the points leave the view
open. The choices are written to ``{out}/ranges.json`` (atomically), so a resumed run reuses them.
:func:`choose_ranges` makes the probes itself, or takes those several ranks made of their shares of
:func:`views_to_probe` (:func:`probe_ranges`).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Optional

from mvsblocks.apps.estimators import DepthEstimator
from mvsblocks.apps.reconstruct.config import ReconstructConfig
from mvsblocks.apps.reconstruct.depth_range import (
    PROBE_FAR,
    PROBE_FAR_LINEAR,
    PROBE_SIZE,
    PROBE_VIEWS,
    SparseEvidence,
    ViewRange,
    probe_extent,
    probe_planes,
    view_range,
)
from mvsblocks.apps.reconstruct.estimators import estimate_view
from mvsblocks.apps.reconstruct.views import SceneViews
from mvsblocks.io import atomic_file

__all__ = ["RANGES", "choose_ranges", "probe_ranges", "read_ranges", "views_to_probe"]

logger = logging.getLogger(__name__)

#: The file of the chosen ranges in the output folder.
RANGES = "ranges.json"

Progress = Callable[..., Iterable]


def _wrap(progress: Optional[Progress], iterable: Iterable, **kwargs: Any) -> Iterable:
    return iterable if progress is None else progress(iterable, **kwargs)


def _probe(views: SceneViews, estimator: DepthEstimator, pair, evidence: SparseEvidence, num_views: int):
    far = PROBE_FAR if estimator.inverse_first_stage else PROBE_FAR_LINEAR
    batch = views.batch(pair, num_views)
    batch = batch._replace(depth_values=probe_planes(evidence, batch.depth_values.shape[1], far)[None])
    depth, confidence = estimate_view(estimator, batch)
    return probe_extent(depth, confidence)


def read_ranges(out_dir: Path) -> Optional[dict[int, dict]]:
    """The ``ranges.json`` of an earlier run in ``out_dir`` (``None`` if there is none or it is unreadable)."""
    try:
        data = json.loads((Path(out_dir) / RANGES).read_text(encoding="utf-8"))
        return {int(view): entry for view, entry in data.items()}
    except (OSError, ValueError, AttributeError):
        return None


def _write(out_dir: Path, ranges: Mapping[int, ViewRange]) -> None:
    data = {str(view): r.to_json() for view, r in sorted(ranges.items())}
    with atomic_file(Path(out_dir) / RANGES, overwrite=True) as temporary:
        temporary.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")


def _from_json(entry: dict) -> ViewRange:
    lo, hi = entry["range"]
    probe = entry.get("probe")
    return ViewRange(float(lo), float(hi), str(entry["how"]), None, None if probe is None else tuple(probe))


def _probe_views(scene_dir: Path, config: ReconstructConfig, estimator: DepthEstimator) -> SceneViews:
    size = min(config.max_size, PROBE_SIZE)
    return SceneViews(scene_dir, size, estimator.size_multiple, estimator.stage_scales, config.num_depth,
                      cache_size=2 * config.num_views + 2)  # fmt: skip


def _reusable(out_dir: Path, views: SceneViews) -> Optional[dict[int, dict]]:
    earlier = read_ranges(out_dir)
    return earlier if earlier is not None and set(earlier) == set(views.view_ids) else None


def _open_views(views: SceneViews, evidence: Mapping[int, SparseEvidence]) -> list[int]:
    return [pair.ref_view for pair in views.pairs if evidence[pair.ref_view].open and pair.src_views]


Probes = dict[int, Optional[tuple[float, float]]]


def _probe_all(views: SceneViews, evidence, config: ReconstructConfig, estimator: DepthEstimator,
               view_ids: list[int], progress: Optional[Progress]) -> Probes:  # fmt: skip
    by_view = {pair.ref_view: pair for pair in views.pairs}
    probes = {}
    for view in _wrap(progress if view_ids else None, view_ids, desc="depth ranges", unit="view"):
        probes[view] = _probe(views, estimator, by_view[view], evidence[view], min(PROBE_VIEWS, config.num_views))
    return probes


def views_to_probe(
    scene_dir: Path,
    evidence: Optional[Mapping[int, SparseEvidence]],
    config: ReconstructConfig,
    estimator: DepthEstimator,
    out_dir: Path,
) -> list[int]:
    """The views :func:`choose_ranges` would probe, in ``pair.txt`` order (none when ``ranges.json`` is reused).

    A sharded run splits them between its ranks (:func:`probe_ranges`) and hands the results to
    :func:`choose_ranges` (``probes=``).
    """
    if config.depth_range is not None or evidence is None:
        return []
    views = _probe_views(scene_dir, config, estimator)
    return [] if _reusable(out_dir, views) is not None else _open_views(views, evidence)


def probe_ranges(
    scene_dir: Path,
    evidence: Mapping[int, SparseEvidence],
    config: ReconstructConfig,
    estimator: DepthEstimator,
    view_ids: list[int],
    progress: Optional[Progress] = None,
) -> dict[int, Optional[tuple[float, float]]]:
    """``{view: probe extent}`` of the views ``view_ids`` (:func:`~.depth_range.probe_extent`; ``None``: untrusted)."""
    return _probe_all(_probe_views(scene_dir, config, estimator), evidence, config, estimator, view_ids, progress)


def choose_ranges(
    scene_dir: Path,
    evidence: Optional[Mapping[int, SparseEvidence]],
    config: ReconstructConfig,
    estimator: DepthEstimator,
    out_dir: Path,
    progress: Optional[Progress] = None,
    probes: Optional[Mapping[int, Optional[tuple[float, float]]]] = None,
) -> dict[int, ViewRange]:
    """The range of every view of the scene in ``scene_dir`` (see the module), also written to ``ranges.json``.

    Args:
        scene_dir: the evaluation-layout scene (a converted COLMAP model or the user's scan).
        evidence: per view, what its sparse points say (``None`` for an evaluation-layout scan).
        config: the run's options (``depth_range``, ``max_size``, ``num_views``, ``num_depth``).
        estimator: the depth estimator, run at a small size on open views.
        out_dir: the output folder (``ranges.json``; an earlier run's file is reused).
        progress: optional ``progress(iterable, **tqdm_kwargs)`` around the loop, when some view is probed.
        probes: the probes of :func:`views_to_probe`'s views, made already (:func:`probe_ranges`, e.g. by
            several ranks); by default they are made here.

    Returns:
        ``{view: ViewRange}`` for every reference view of ``pair.txt``.
    """
    views = _probe_views(scene_dir, config, estimator)
    earlier = _reusable(out_dir, views)
    if earlier is not None:
        logger.info("reusing the depth ranges of %s", Path(out_dir) / RANGES)
        return {view: _from_json(entry) for view, entry in earlier.items()}
    if probes is None:  # probed here, on the views read above
        wanted = [] if config.depth_range is not None or evidence is None else _open_views(views, evidence)
        probes = _probe_all(views, evidence, config, estimator, wanted, progress)
    ranges: dict[int, ViewRange] = {}
    for pair in views.pairs:
        view = pair.ref_view
        if config.depth_range is not None:
            ranges[view] = ViewRange(*map(float, config.depth_range), "depth_range")
        elif evidence is None:
            _, cam = views.sweep(views.cam(view))
            ranges[view] = ViewRange(float(cam.depth_min), float(cam.depth_max), "cams")
        elif evidence[view].open and pair.src_views:
            ranges[view] = view_range(evidence[view], probes[view])
        else:
            ranges[view] = view_range(evidence[view], None)
        logger.debug("view %d: depth range %.4g-%.4g (%s)", view, ranges[view].lo, ranges[view].hi, ranges[view].how)
    _write(out_dir, ranges)
    return ranges
