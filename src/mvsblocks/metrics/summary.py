"""The console text of an evaluation: units, the thresholds used, depth and cloud metrics.

:func:`summary_lines` reads the JSON-ready result of :func:`mvsblocks.apps.evaluation.run_evaluation` (or
its ``metrics.json``); a value written as ``None`` reads ``undefined`` when its key is listed under
``"undefined"`` (a metric over an empty set) and ``inf`` otherwise (an error).
"""

from __future__ import annotations

from typing import Any

from mvsblocks.metrics.results import RESAMPLING, UNITS

__all__ = ["summary_lines"]


def _number(section: dict[str, Any], key: str, percent: bool = False) -> str:
    """One value of a JSON-ready section: ``undefined`` (NaN), ``inf`` (an error) or the number."""
    value = section.get(key)
    if value is None:
        return "undefined" if key in section.get("undefined", ()) else "inf"
    return f"{100 * value:.1f} %" if percent else f"{value:.4g}"


def _depth_lines(depth: dict[str, Any]) -> list[str]:
    pooled, thresholds = depth["pooled"], depth.get("thresholds", [])
    head = f"depth: {len(depth['views'])} view(s) with GT"
    if depth.get("missing_gt"):
        head += f", {len(depth['missing_gt'])} without"
    if depth.get("resampled"):
        head += f"; {len(depth['resampled'])} scored on the {RESAMPLING}"
    within = pooled.get("within") or []
    shares = ", ".join(
        f"within {t:g}: " + ("undefined" if w is None else f"{100 * w:.1f} %") for t, w in zip(thresholds, within)
    )
    errors = ", ".join(f"{key} {_number(pooled, key)}" for key in ("mae", "rmse", "median"))
    bad = pooled.get("nonfinite_count", 0)
    listed = ", ".join(f"{t:g}" for t in thresholds)
    lines = [head, f"  thresholds: {listed} (scene units)", f"  pooled: {errors}; {shares}"]
    if bad:
        finite = ", ".join(f"{key[7:]} {_number(pooled, key)}" for key in ("finite_mae", "finite_rmse"))
        lines.append(f"  finite predictions only: {finite}")
    return [*lines, f"  ({pooled.get('count', 0)} valid pixels, {bad} non-finite predictions)"]


def _cloud_lines(cloud: dict[str, Any]) -> list[str]:
    dtu, scores, settings = cloud["dtu"], cloud["fscore"], cloud.get("settings", {})
    density, cap, tau = settings.get("density", 0), settings.get("max_distance", 0), scores.get("tau", 0)
    lines = [
        f"cloud: {cloud.get('pred', '?')} ({scores.get('num_pred', 0)} points) against {cloud.get('gt', '?')} "
        f"({dtu.get('num_gt', 0)} points evaluated)",
        f"  DTU, thinned at density {density:g}, distances above {cap:g} left out: accuracy "
        f"{_number(dtu, 'accuracy')}, completeness {_number(dtu, 'completeness')}, overall {_number(dtu, 'overall')} "
        f"({dtu.get('num_pred', 0)} prediction points evaluated)",
        f"  F-score at tau {tau:g}: precision {_number(scores, 'precision', True)}, "
        f"recall {_number(scores, 'recall', True)}, F-score {_number(scores, 'fscore', True)}",
    ]
    if dtu.get("undefined") or scores.get("undefined"):
        lines.append("  (undefined: a mean or share over no point, e.g. the accuracy of an empty prediction)")
    return lines


def summary_lines(result: dict[str, Any]) -> list[str]:
    """The lines of the summary (see :func:`mvsblocks.apps.evaluation.evaluation_summary`).

    Example:
        >>> summary_lines({"reconstruction": "out"})[1:]
        ['depth: not evaluated (no GT depth maps given)', 'cloud: not evaluated (no GT cloud, and no GT depth maps \
with cams to build one from)']
    """
    lines = [f"evaluated {result.get('reconstruction', '?')}; distances in {UNITS}"]
    lines += _depth_lines(result["depth"]) if result.get("depth") else ["depth: not evaluated (no GT depth maps given)"]
    if result.get("cloud"):
        lines += _cloud_lines(result["cloud"])
    else:
        lines.append("cloud: not evaluated (no GT cloud, and no GT depth maps with cams to build one from)")
    if result.get("output"):
        lines.append(f"metrics written to {result['output']}")
    return lines
