"""The run folder of ``mvsblocks train``: ``config.json``, ``metrics.jsonl`` and the refusal to overwrite.

A fresh run refuses a non-empty folder, and a resumed run refuses to overwrite checkpoints newer than the
one it resumed, unless ``force``. ``config.json`` is the run's :class:`TrainConfig` as
``settings.to_plain`` writes it (nested), a file ``--config`` accepts as is: what the run records
(:func:`~mvsblocks.apps.training.resumed.recorded_config`, as each checkpoint's ``train_config``), rewritten
when a resumed run changes an option it may change; ``metrics.jsonl`` gets one
line per epoch (with the validation metrics when it was validated), always valid JSON: a non-finite
number is written as ``null`` and its key listed under ``"nonfinite"``. A resumed run first drops the
lines after the position it resumed (they belong to the abandoned continuation) and the temporary files
a killed save left behind.

Example:
    >>> finite_record({"epoch": 0, "val_loss": float("nan"), "mae": 1.5})
    {'epoch': 0, 'val_loss': None, 'mae': 1.5, 'nonfinite': ['val_loss']}
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Optional

from mvsblocks.apps.training import checkpoint as ckpt
from mvsblocks.apps.training.config import TrainConfig
from mvsblocks.apps.training.resumed import recorded_config
from mvsblocks.io.atomic import atomic_write_text
from mvsblocks.settings import to_plain

__all__ = [
    "CONFIG_FILE",
    "METRICS_FILE",
    "append_metrics",
    "check_run_folder",
    "finite_record",
    "prepare_run_folder",
    "truncate_metrics",
]

logger = logging.getLogger("mvsblocks.train")

METRICS_FILE = "metrics.jsonl"
CONFIG_FILE = "config.json"


def check_run_folder(config: TrainConfig, run_dir: Optional[Path], resume: Optional[Mapping[str, Any]]) -> None:
    """Raise ``FileExistsError`` unless training into ``run_dir`` overwrites nothing (or ``config.force``)."""
    if run_dir is None or config.force:
        return
    if resume is None:
        if run_dir.exists() and (not run_dir.is_dir() or any(run_dir.iterdir())):
            raise FileExistsError(
                f"run folder {run_dir} is not empty; pass --force to reuse it or --resume to continue its run"
            )
        return
    key = ckpt.position_key(resume["epoch"], resume.get("epoch_complete", True), resume["step"])
    pending = ckpt.pending_checkpoints(run_dir, key)
    if pending:
        raise FileExistsError(
            f"checkpoint {pending[0]} is newer than the one resumed ({resume['path']}) and would be overwritten; "
            "pass --force to overwrite it, or resume from the newest checkpoint"
        )


def prepare_run_folder(config: TrainConfig, run_dir: Path, resumed_at: Optional[tuple[int, int]] = None) -> None:
    """Create ``run_dir`` and remove the trainer's stale temporary files.

    Every run writes ``config.json`` (what it records, :func:`~mvsblocks.apps.training.resumed.recorded_config`);
    a fresh run starts ``metrics.jsonl`` anew, a resumed one (at the position key ``resumed_at``, see
    :func:`~mvsblocks.apps.training.checkpoint.position_key`) keeps the metrics up to it.
    """
    run_dir.mkdir(parents=True, exist_ok=True)
    for stale in ckpt.stale_temporaries(run_dir):
        logger.warning("removing %s, left by an interrupted save", stale)
        stale.unlink(missing_ok=True)
    atomic_write_text(json.dumps(to_plain(recorded_config(config, run_dir)), indent=2) + "\n", run_dir / CONFIG_FILE)
    if config.resume is None:
        (run_dir / METRICS_FILE).unlink(missing_ok=True)
    elif resumed_at is not None:
        truncate_metrics(run_dir, resumed_at)


def finite_record(record: Mapping[str, Any]) -> dict[str, Any]:
    """``record`` with non-finite floats as ``None`` and their keys under ``"nonfinite"`` (when any)."""
    out = {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in record.items()}
    bad = [k for k, v in record.items() if isinstance(v, float) and not math.isfinite(v)]
    if bad:
        out["nonfinite"] = bad
    return out


def append_metrics(run_dir: Path, record: Mapping[str, Any]) -> None:
    """Append one JSON line (:func:`finite_record`) to ``run_dir / metrics.jsonl`` (flushed and fsynced)."""
    line = finite_record(record)
    bad = [k for k, v in record.items() if isinstance(v, float) and not math.isfinite(v)]
    if bad:  # (not line["nonfinite"]: a validation record has a count of that name)
        logger.warning("epoch %s: %s not finite, written as null", record.get("epoch"), bad)
    with open(run_dir / METRICS_FILE, "a", encoding="utf-8") as handle:
        handle.write(json.dumps(line, allow_nan=False) + "\n")
        handle.flush()
        os.fsync(handle.fileno())


def _record_key(record: Any) -> Optional[tuple[int, int]]:
    try:
        return ckpt.position_key(int(record["epoch"]), bool(record.get("epoch_complete", True)), int(record["step"]))
    except (TypeError, KeyError, ValueError):
        return None


def truncate_metrics(run_dir: Path, resumed_at: tuple[int, int]) -> int:
    """Drop the lines of ``metrics.jsonl`` after the position key ``resumed_at`` (and unreadable ones).

    Returns:
        How many lines were dropped (the file is rewritten atomically only when some were).
    """
    path = run_dir / METRICS_FILE
    if not path.is_file():
        return 0
    kept: list[str] = []
    lines = path.read_text(encoding="utf-8").splitlines()
    for line in lines:
        try:
            key = _record_key(json.loads(line))
        except json.JSONDecodeError:
            key = None  # e.g. a line cut short by a crash
        if key is not None and key <= resumed_at:
            kept.append(line)
    dropped = len(lines) - len(kept)
    if dropped:
        logger.info("%s: dropping %d line(s) after the resumed position", path, dropped)
        atomic_write_text("".join(line + "\n" for line in kept), path)
    return dropped
