"""The run folder of ``mvsblocks train``: ``config.json``, ``metrics.jsonl`` and the refusal to overwrite.

A fresh run refuses a non-empty folder, and a resumed run refuses to overwrite checkpoints newer than the
one it resumed, unless ``force``. ``config.json`` is the run's :class:`TrainConfig` as
``settings.to_plain`` writes it (nested), a file ``--config`` accepts as is; ``metrics.jsonl`` gets one
line per validation.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Optional

from mvsblocks.settings import to_plain
from mvsblocks.training import checkpoint as ckpt
from mvsblocks.training.config import TrainConfig

__all__ = ["CONFIG_FILE", "METRICS_FILE", "append_metrics", "check_run_folder", "prepare_run_folder"]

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


def prepare_run_folder(config: TrainConfig, run_dir: Path) -> None:
    """Create ``run_dir``; a fresh run (not resumed) writes ``config.json`` and starts ``metrics.jsonl`` anew."""
    run_dir.mkdir(parents=True, exist_ok=True)
    if config.resume is None:
        ckpt.atomic_write_text(json.dumps(to_plain(config), indent=2) + "\n", run_dir / CONFIG_FILE)
        (run_dir / METRICS_FILE).unlink(missing_ok=True)


def append_metrics(run_dir: Path, record: Mapping[str, Any]) -> None:
    """Append one JSON line to ``run_dir / metrics.jsonl`` (flushed and fsynced)."""
    with open(run_dir / METRICS_FILE, "a", encoding="utf-8") as handle:
        handle.write(json.dumps(record, allow_nan=False) + "\n")
        handle.flush()
        os.fsync(handle.fileno())
