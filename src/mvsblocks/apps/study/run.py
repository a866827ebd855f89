"""``mvsblocks study``: train every variant at every seed under one budget, evaluate, time, aggregate.

The study folder (``out``) holds:

- ``config.json``: the study's options; a later invocation must agree with it (except the fields of
  :data:`~mvsblocks.apps.study.config.RUN_LOCAL`), and then resumes;
- ``runs/<variant>-seed<seed>/``: the ``mvsblocks train`` run folders; ``init/``: their initial weights;
- ``results/<variant>-seed<seed>.json``: one run's metrics, written when it is evaluated; a run with a
  result is neither retrained nor re-evaluated;
- ``study.json``: the whole report (options, command, per-run records, per-variant mean ± spread, the
  timing, the durations), from which ``docs/study.md``'s tables and figures are made
  (:mod:`mvsblocks.apps.study.report`).
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Callable, Optional

import torch

from mvsblocks.apps.study.aggregate import aggregate_runs, mean_spread
from mvsblocks.apps.study.config import RUN_LOCAL, StudyConfig
from mvsblocks.apps.study.evaluate import evaluate_model
from mvsblocks.apps.study.scenes import study_scenes
from mvsblocks.apps.study.timing import measure_study
from mvsblocks.apps.study.training import run_name, train_run
from mvsblocks.apps.study.variants import VARIANTS
from mvsblocks.apps.weights import resolve_device
from mvsblocks.io import atomic_file
from mvsblocks.settings import from_plain, to_plain
from mvsblocks.validation import RangeError

__all__ = ["REPORT_FILE", "command_line", "run_study"]

logger = logging.getLogger("mvsblocks.apps.study")

REPORT_FILE = "study.json"


def command_line(config: StudyConfig) -> str:
    """The ``mvsblocks study`` command that gives ``config`` (the flags of the non-default fields).

    Example:
        >>> command_line(StudyConfig(out="s", steps=40, seeds=(0, 1)))
        'mvsblocks study --out s --seeds 0 1 --steps 40'
    """
    default, parts = to_plain(StudyConfig()), ["mvsblocks study"]
    for key, value in to_plain(config).items():
        if value == default[key]:
            continue
        flag = "--" + key.replace("_", "-")
        if isinstance(value, bool):
            parts.append(flag if value else "--no-" + key.replace("_", "-"))
        elif isinstance(value, list):
            parts.append(" ".join([flag, *map(str, value)]))
        else:
            parts.append(f"{flag} {value}")
    return " ".join(parts)


def _check_folder(config: StudyConfig, root: Path) -> None:
    """Refuse a folder of another study, or an existing report without ``force``; write ``config.json``."""
    stored_path = root / "config.json"
    if stored_path.is_file():
        stored = to_plain(from_plain(StudyConfig, json.loads(stored_path.read_text()), str(stored_path)))
        current = to_plain(config)
        differ = [key for key in current if key not in RUN_LOCAL and stored[key] != current[key]]
        if differ:
            shown = "; ".join(f"`{k}`: folder {stored[k]!r} vs now {current[k]!r}" for k in differ)
            message = f"`out` {root} holds a study with other options ({shown}); use another folder"
            raise RangeError(message, argument="out", expected="a folder of this study's options", got=differ)
    elif root.is_dir() and any(root.iterdir()):
        raise FileExistsError(f"`out` {root} is a non-empty folder without a study's config.json; use another folder")
    if (root / REPORT_FILE).exists() and not config.force:
        raise FileExistsError(f"{root / REPORT_FILE} exists; pass force=True (--force) to replace it (`out`)")
    root.mkdir(parents=True, exist_ok=True)
    if not stored_path.is_file():
        with atomic_file(stored_path, overwrite=False) as path:
            path.write_text(json.dumps(to_plain(config), indent=1) + "\n")


def _labelled(progress: Optional[Callable[..., Iterable]], name: str) -> Optional[Callable[..., Iterable]]:
    """``progress`` with the run's name in front of each bar's description."""
    if progress is None:
        return None
    return lambda iterable, **kwargs: progress(iterable, **{**kwargs, "desc": f"{name} {kwargs.get('desc', '')}"})


def _run_record(config: StudyConfig, variant: str, seed: int, scenes, device, progress) -> dict[str, Any]:
    path = Path(str(config.out)) / "results" / f"{run_name(variant, seed)}.json"
    if path.is_file():
        return json.loads(path.read_text())
    model, summary = train_run(config, variant, seed, _labelled(progress, run_name(variant, seed)))
    started = time.perf_counter()
    metrics = evaluate_model(model.to(device), scenes, device, config.max_distance)
    record = {"variant": variant, "seed": seed, **summary, "eval_s": round(time.perf_counter() - started, 1)}
    record["metrics"] = metrics
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path, overwrite=False) as target:
        target.write_text(json.dumps(record) + "\n")
    logger.info("%s: mae %.4g, stage-3 coverage %.3f", path.stem, metrics["mae"], metrics["stage3_coverage"])
    return record


def _summary(records: list[dict[str, Any]]) -> dict[str, Any]:
    summary = aggregate_runs([r["metrics"] for r in records])
    summary["train_s"] = mean_spread([r["train_s"] for r in records])
    return summary


def run_study(config: StudyConfig, progress: Optional[Callable[..., Iterable]] = None) -> dict[str, Any]:
    """Run (or resume) the study ``config`` describes and write ``<out>/study.json``.

    Args:
        config: the :class:`~mvsblocks.apps.study.StudyConfig` (``out`` is required).
        progress: optional ``tqdm``-like wrapper of each epoch's batches.

    Returns:
        The report: ``{"command", "config", "variants": {name: {"label", "runs", "summary"}}, "timing",
        "duration_s"}``.

    Raises:
        ValueError: no ``out``, or ``out`` holds a study with other options (a
            :class:`~mvsblocks.validation.RangeError` about ``out``).
        FileExistsError: ``out`` is a non-empty folder of something else, or ``study.json`` exists
            without ``force``.
    """
    if config.out is None:
        raise ValueError("`out` must name the study folder")
    root = Path(config.out)
    _check_folder(config, root)
    started, device = time.perf_counter(), resolve_device(config.device)
    scenes = study_scenes(config)
    variants: dict[str, Any] = {}
    for variant in config.variants:
        records = [_run_record(config, variant, seed, scenes, device, progress) for seed in config.seeds]
        variants[variant] = {"label": VARIANTS[variant].label, "runs": records, "summary": _summary(records)}
    report = {
        "command": command_line(config),
        "config": to_plain(config),
        "scenes": len(scenes),
        "device": str(device),
        "variants": variants,
        "timing": measure_study(root, config, torch.get_num_threads()),
        "duration_s": {
            "train": round(sum(r["train_s"] for v in variants.values() for r in v["runs"]), 1),
            "eval": round(sum(r["eval_s"] for v in variants.values() for r in v["runs"]), 1),
            "this_invocation": round(time.perf_counter() - started, 1),
        },
    }
    with atomic_file(root / REPORT_FILE, overwrite=config.force) as path:
        path.write_text(json.dumps(report, indent=1) + "\n")
    return report
