"""The range pass of a reconstruction: one :class:`~mvsblocks.apps.reconstruct.depth_range.ViewRange` per view.

Before the depth maps, each view gets its range (rules in :mod:`~mvsblocks.apps.reconstruct.depth_range`):
``depth_range`` when given; an evaluation-layout scan's own cams otherwise; for a COLMAP model the
sparse range, widened by a low-resolution probe of the depth estimator where the points leave the view
open. The choices are written to ``{out}/ranges.json`` (atomically), so a resumed run reuses them.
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

__all__ = ["RANGES", "choose_ranges", "read_ranges"]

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


def choose_ranges(
    scene_dir: Path,
    evidence: Optional[Mapping[int, SparseEvidence]],
    config: ReconstructConfig,
    estimator: DepthEstimator,
    out_dir: Path,
    progress: Optional[Progress] = None,
) -> dict[int, ViewRange]:
    """The range of every view of the scene in ``scene_dir`` (see the module), also written to ``ranges.json``.

    Args:
        scene_dir: the evaluation-layout scene (a converted COLMAP model or the user's scan).
        evidence: per view, what its sparse points say (``None`` for an evaluation-layout scan).
        config: the run's options (``depth_range``, ``max_size``, ``num_views``, ``num_depth``).
        estimator: the depth estimator, run at a small size on open views.
        out_dir: the output folder (``ranges.json``; an earlier run's file is reused).
        progress: optional ``progress(iterable, **tqdm_kwargs)`` around the loop, when some view is probed.

    Returns:
        ``{view: ViewRange}`` for every reference view of ``pair.txt``.
    """
    size = min(config.max_size, PROBE_SIZE)
    views = SceneViews(scene_dir, size, estimator.size_multiple, estimator.stage_scales, config.num_depth,
                       cache_size=2 * config.num_views + 2)  # fmt: skip
    earlier = read_ranges(out_dir)
    if earlier is not None and set(earlier) == set(views.view_ids):
        logger.info("reusing the depth ranges of %s", Path(out_dir) / RANGES)
        return {view: _from_json(entry) for view, entry in earlier.items()}
    ranges: dict[int, ViewRange] = {}
    probing = config.depth_range is None and evidence is not None and any(e.open for e in evidence.values())
    for pair in _wrap(progress if probing else None, views.pairs, desc="depth ranges", unit="view"):
        view = pair.ref_view
        if config.depth_range is not None:
            ranges[view] = ViewRange(*map(float, config.depth_range), "depth_range")
        elif evidence is None:
            _, cam = views.sweep(views.cam(view))
            ranges[view] = ViewRange(float(cam.depth_min), float(cam.depth_max), "cams")
        elif evidence[view].open and pair.src_views:
            probe = _probe(views, estimator, pair, evidence[view], min(PROBE_VIEWS, config.num_views))
            ranges[view] = view_range(evidence[view], probe)
        else:
            ranges[view] = view_range(evidence[view], None)
        logger.debug("view %d: depth range %.4g-%.4g (%s)", view, ranges[view].lo, ranges[view].hi, ranges[view].how)
    _write(out_dir, ranges)
    return ranges
