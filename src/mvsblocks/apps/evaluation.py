"""Evaluate a reconstruction: depth maps against GT depth maps, and a fused cloud against a GT cloud.

:class:`EvaluateConfig` and :func:`run_evaluation` are what ``mvsblocks evaluate`` calls, and
:func:`evaluation_summary` the text it prints. The parts:

- :func:`evaluate_depth_maps` (:mod:`mvsblocks.metrics.results`): every predicted ``.pfm`` against the
  GT of the same name, per view and pooled. A prediction at another resolution than its GT (``reconstruct
  --max-size``: downscaled, then centre-cropped to multiples of 32) is scored against the GT **resampled
  to the prediction's grid** through the cams of both (:mod:`mvsblocks.metrics.scan_truth`: the nearest
  GT pixel along each predicted pixel's ray; a pixel outside the GT image, or where the GT mask is off,
  is invalid).
- :func:`evaluate_cloud`: a predicted PLY against a GT PLY or points, DTU protocol and F-score.
- :func:`gt_cloud_from_depths`: a GT cloud back-projected from the GT depth maps, masks and cams of a
  scan; :func:`run_evaluation` uses it when no GT cloud is given (``gt_cloud_from_depths``), so a
  ``mvsblocks generate`` scene gets cloud metrics too.

Units: every distance (the depth thresholds, ``tau``, ``density``, ``max_distance`` and the results) is
in scene units, those of the cams: mm on DTU, where the defaults (thinning 0.2, cap 20, ``tau`` 1) come
from; metres for a COLMAP model in metres, where those defaults are 20 cm, 20 m and 1 m.

The results are JSON-ready (:func:`json_ready`): ``None`` for a number that is not finite, its key under
``"nonfinite"``, and also under ``"undefined"`` when it is NaN (a metric over an empty set, e.g. the
accuracy of an empty prediction: undefined, not perfect).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional, Union

from mvsblocks.io import atomic_file
from mvsblocks.metrics.results import UNITS, evaluate_cloud, evaluate_depth_maps, json_ready
from mvsblocks.metrics.scan_truth import cams_root, gt_cloud_from_depths
from mvsblocks.metrics.summary import summary_lines
from mvsblocks.settings import documented, setting
from mvsblocks.validation import MissingPathError

__all__ = [
    "UNITS",
    "EvaluateConfig",
    "evaluate_cloud",
    "evaluate_depth_maps",
    "evaluation_summary",
    "gt_cloud_from_depths",
    "json_ready",
    "run_evaluation",
]

logger = logging.getLogger(__name__)
PathLike = Union[str, Path]


@documented
@dataclass(frozen=True)
class EvaluateConfig:
    """What ``mvsblocks evaluate RECONSTRUCTION`` compares, and how.

    Every distance is in scene units, those of the cams: mm on DTU (where the defaults come from),
    metres for a COLMAP model in metres (where thinning at 0.2 keeps one point per 20 cm).

    Example:
        >>> EvaluateConfig().tau, EvaluateConfig().backend, EvaluateConfig().gt_cloud_from_depths
        (1.0, 'auto', True)
    """

    gt_depths: Optional[str] = setting(
        None,
        "GT depth maps: a scan folder (depths/, masks/, cams/) or a folder of .pfm. A prediction at another "
        "resolution (reconstruct --max-size: downscaled, then cropped) is scored against the GT resampled to its "
        "grid through both folders' cams (nearest GT pixel; invalid outside the GT image or where the mask is off).",
    )
    masks: Optional[str] = setting(None, "Folder of {view}.png masks (default: the scan's masks/).")
    gt_cloud: Optional[str] = setting(None, "GT point cloud (.ply) for the DTU and F-score metrics.")
    gt_cloud_from_depths: bool = setting(
        True,
        "Without a GT cloud: back-project the GT depth maps of the GT scan (its masks and cams) into one GT "
        "cloud, thinned at the density, and score the reconstruction's fused.ply against it (every valid pixel "
        "of every view: on large scans such as DTU give the GT cloud instead).",
    )
    obs_mask: Optional[str] = setting(None, "DTU ObsMask*.mat: only observed prediction points count for accuracy.")
    plane: Optional[str] = setting(None, "DTU Plane*.mat: only GT points above it count for completeness.")
    thresholds: tuple[float, ...] = setting(
        (1.0, 2.0, 4.0), "Depth-error thresholds, in scene units (those of the cams: mm on DTU)."
    )
    tau: float = setting(1.0, "F-score distance threshold, in scene units (mm on DTU; metres for COLMAP in metres).")
    density: float = setting(
        0.2,
        "DTU thinning: keep prediction points at least this far apart, in scene units (0.2 mm on DTU; on a "
        "COLMAP scene in metres 0.2 is 20 cm, so pass e.g. 0.002; 0: keep all).",
    )
    max_distance: float = setting(
        20.0, "DTU outlier cap, in scene units (20 mm on DTU): distances above it leave the means."
    )
    backend: str = setting("auto", "Nearest-neighbour search.", choices=("auto", "kdtree", "torch"))
    output: Optional[str] = setting(None, "Write the metrics JSON here (default: RECONSTRUCTION/metrics.json).")
    force: bool = setting(False, "Overwrite an existing metrics JSON.")


def _existing(path: Optional[str], name: str, kind: str) -> None:
    """Raise a ``MissingPathError`` (a ``FileNotFoundError``) naming the field ``name`` if ``path`` is no ``kind``."""
    if path is None:
        return
    ok = Path(path).is_dir() if kind == "folder" else Path(path).is_file()
    if not ok:
        raise MissingPathError(f"`{name}` must be a {kind}, got {str(path)!r}", argument=name, expected=kind)


def _check_inputs(root: Path, config: EvaluateConfig) -> None:
    """Every path of the run exists, before anything is computed (messages name the config fields)."""
    if config.gt_depths is None and config.gt_cloud is None:
        raise ValueError("nothing to evaluate: set `gt_depths` and/or `gt_cloud`")
    if root.suffix.lower() == ".ply":
        _existing(str(root), "reconstruction", "file")
    elif not root.is_dir():
        message = f"`reconstruction` must be a reconstruct output folder or a .ply file, got {str(root)!r}"
        raise MissingPathError(message, argument="reconstruction", expected="folder or .ply file")
    _existing(config.gt_depths, "gt_depths", "folder")
    _existing(config.masks, "masks", "folder")
    for name in ("gt_cloud", "obs_mask", "plane"):
        _existing(getattr(config, name), name, "file")


def _output(root: Path, config: EvaluateConfig) -> Path:
    output = Path(config.output) if config.output else (root.parent if root.suffix else root) / "metrics.json"
    if output.is_dir():
        raise FileExistsError(f"`output` {str(output)!r} is a folder; give a file path")
    if output.exists() and not config.force:
        raise FileExistsError(f"{output} already exists; pass `force` to replace it")
    return output


def _gt_cloud(root: Path, config: EvaluateConfig) -> tuple[Any, Optional[str]]:
    """(the GT cloud to score against, or ``None``; its description when built from the GT depths)."""
    if config.gt_cloud is not None:
        return config.gt_cloud, None
    if config.gt_depths is None or not config.gt_cloud_from_depths:
        return None, None
    scan = cams_root(Path(config.gt_depths))
    if not (scan / "cams").is_dir():
        logger.info("no cams/ in %s: no GT cloud from the GT depth maps", scan)
        return None, None
    if root.suffix.lower() != ".ply" and not (root / "fused.ply").is_file():
        logger.warning("no fused.ply in %s: no cloud metrics", root)
        return None, None
    points = gt_cloud_from_depths(config.gt_depths, config.masks, density=config.density)
    return points, f"the GT depth maps of {scan} (back-projected with its cams, thinned at {config.density:g})"


def run_evaluation(reconstruction: PathLike, config: EvaluateConfig = EvaluateConfig()) -> dict[str, Any]:
    """Evaluate a ``mvsblocks reconstruct`` folder (or a ``.ply``) and write the JSON; returns the dict.

    ``"depth"`` holds :func:`evaluate_depth_maps` (when ``gt_depths`` is set and the reconstruction is a
    folder); ``"cloud"`` holds :func:`evaluate_cloud` of ``fused.ply`` (or the given ``.ply``) against
    ``gt_cloud``, or, without one, against :func:`gt_cloud_from_depths` of ``gt_depths`` when that scan
    has cams (and ``gt_cloud_from_depths`` is on). ``"units"`` says what the distances are in. Every path
    is checked, and an existing JSON refused, before anything is computed.

    Raises:
        ValueError: neither ``gt_depths`` nor ``gt_cloud`` is set, or nothing can be evaluated.
        FileNotFoundError: a path of ``reconstruction`` or of the config is missing (named by its field).
        FileExistsError: the JSON exists and ``force`` is not set.
    """
    root = Path(reconstruction)
    _check_inputs(root, config)
    output = _output(root, config)
    result: dict[str, Any] = {"reconstruction": str(root), "units": UNITS}
    if config.gt_depths is not None and root.is_dir():
        result["depth"] = evaluate_depth_maps(
            root, config.gt_depths, mask_dir=config.masks, thresholds=config.thresholds
        )
    gt, built = _gt_cloud(root, config)
    if gt is not None:
        ply = root if root.suffix.lower() == ".ply" else root / "fused.ply"
        result["cloud"] = evaluate_cloud(
            ply,
            gt,
            tau=config.tau,
            density=config.density,
            max_distance=config.max_distance,
            observation_mask=config.obs_mask,
            ground_plane=config.plane,
            backend=config.backend,
        )
        if built is not None:
            result["cloud"]["gt"] = built
    if "depth" not in result and "cloud" not in result:
        raise ValueError(
            f"nothing to evaluate in {str(root)!r}: a .ply `reconstruction` needs `gt_cloud`, or `gt_depths` "
            "with cams/ to build the GT cloud from"
        )
    _write(output, result, config.force)
    result["output"] = str(output)
    return result


def _write(output: Path, result: dict[str, Any], force: bool) -> None:
    try:
        with atomic_file(output, force) as staged:
            staged.write_text(json.dumps(result, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    except FileExistsError:  # written by someone else since the check
        raise FileExistsError(f"{output} already exists; pass `force` to replace it") from None


def evaluation_summary(result: dict[str, Any]) -> str:
    """The console text of :func:`run_evaluation`'s result: units, the thresholds used, depth and cloud metrics.

    Args:
        result: what :func:`run_evaluation` returns (or its JSON, read back).

    Returns:
        Multi-line text, without a trailing newline; a section that was not evaluated says so in one line
        (never an empty ``cloud:`` line); an undefined value (a metric over no point) reads ``undefined``.

    Example:
        >>> import torch
        >>> cloud = evaluate_cloud(torch.zeros(0, 3), torch.ones(2, 3))
        >>> print(evaluation_summary({"reconstruction": "out", "cloud": cloud}).splitlines()[3])
          DTU, thinned at density 0.2, distances above 20 left out: accuracy undefined, completeness inf, \
overall undefined (0 prediction points evaluated)
    """
    return "\n".join(summary_lines(result))
