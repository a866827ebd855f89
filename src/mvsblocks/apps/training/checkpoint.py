"""Training checkpoints: names, atomic writes, RNG state, and reading them back safely.

A checkpoint is a dict of plain Python types and tensors only, so ``torch.load(weights_only=True)``
(and :func:`mvsblocks.models.load_checkpoint_file`) reads it::

    {"epoch": int,            # 0-based index of the last epoch trained in
     "epoch_complete": bool,  # False when --max-steps stopped the run inside that epoch
     "batch_in_epoch": int,   # steps done in that epoch
     "step": int,             # optimiser steps in total
     "model": state_dict,     # DDRNet's keys (no "module." prefix)
     "optimizer": ..., "scheduler": ...,
     "config": dict,          # DDRNetConfig fields, settings.to_plain(model.config) (tuples as lists)
     "train_config": dict,    # settings.to_plain(TrainConfig), nested {"model": {...}, ...}
     "rng": {"torch": ByteTensor, "cuda": [ByteTensor], "numpy": {...}, "python": [...]},
     "epoch_totals": {"loss_sum": float, "loss_count": int, "skipped_steps": int},  # the epoch so far
     "skipped_steps": int,    # non-finite steps skipped in total (skip_nonfinite)
     "format": "mvsblocks.train/1",
     "sha256": str}           # the content's digest (mvsblocks.io.checksum), verified when read

Older checkpoints lack the last three entries; they still load (a warning says they cannot be verified).
A payload with non-finite weights is never built, so never written.
"""

from __future__ import annotations

import os
import random
import re
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Optional, Union

import numpy as np
import torch

from mvsblocks.apps.training.guard import NonFiniteError, nonfinite_names
from mvsblocks.io.atomic import atomic_file
from mvsblocks.io.atomic import atomic_write_text as atomic_write_text  # tests/io/test_special_targets.py
from mvsblocks.io.checksum import verify_checksum, with_checksum
from mvsblocks.models.config import DDRNetConfig
from mvsblocks.settings import from_plain, to_plain

__all__ = [
    "CHECKPOINT_FORMAT",
    "atomic_save",
    "checkpoint_files",
    "checkpoint_name",
    "checkpoint_payload",
    "get_rng_state",
    "latest_checkpoint",
    "model_config_from_dict",
    "pending_checkpoints",
    "position_key",
    "read_training_checkpoint",
    "set_rng_state",
    "stale_temporaries",
]

CHECKPOINT_FORMAT = "mvsblocks.train/1"
_NAME = re.compile(r"^model_(\d{6})(?:_step(\d{8}))?\.ckpt$")
#: the temporaries :func:`~mvsblocks.io.atomic_file` leaves for the trainer's own files when killed
_TEMPORARY = re.compile(r"^\.(model_\d{6}(?:_step\d{8})?\.ckpt|config\.json|metrics\.jsonl)\.[0-9a-f]{12}\.partial$")


def checkpoint_name(epoch: int, complete: bool, step: int) -> str:
    """``model_{epoch:06d}.ckpt`` after a whole epoch (the official naming), else ``..._step{step:08d}.ckpt``."""
    return f"model_{epoch:06d}.ckpt" if complete else f"model_{epoch:06d}_step{step:08d}.ckpt"


def _sort_key(path: Path) -> tuple[int, int]:
    match = _NAME.match(path.name)
    assert match is not None
    epoch = int(match.group(1))
    # an epoch's final checkpoint comes after that epoch's mid-epoch ones
    return epoch, int(match.group(2)) if match.group(2) else 1 << 62


def checkpoint_files(folder: Union[str, os.PathLike]) -> list[Path]:
    """The trainer's checkpoint files in ``folder``, oldest first."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return sorted((p for p in folder.iterdir() if _NAME.match(p.name) and p.is_file()), key=_sort_key)


def latest_checkpoint(folder: Union[str, os.PathLike]) -> Path:
    """The newest trainer checkpoint in a run folder.

    Raises:
        FileNotFoundError: none there.
    """
    files = checkpoint_files(folder)
    if not files:
        raise FileNotFoundError(f"no checkpoint (model_*.ckpt) in run folder {folder}")
    return files[-1]


def model_config_from_dict(values: Mapping[str, Any], source: str = "checkpoint `config`") -> DDRNetConfig:
    """The :class:`DDRNetConfig` stored in a checkpoint's ``"config"`` entry (``settings.from_plain``)."""
    return from_plain(DDRNetConfig, values, source)


def checkpoint_payload(
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    scheduler: Any,
    train_config: Any,
    position: tuple[int, bool, int, int],
    extra: Optional[Mapping[str, Any]] = None,
) -> dict[str, Any]:
    """What a trainer checkpoint holds, at ``position = (epoch, epoch_complete, batch_in_epoch, step)``.

    ``extra`` entries are added; the ``sha256`` checksum covers everything.

    Raises:
        NonFiniteError: a weight or buffer of ``model`` is not finite (such a state is never saved).
    """
    epoch, complete, batch, step = position
    state = model.state_dict()
    bad = nonfinite_names(state.items())
    if bad:
        raise NonFiniteError(f"refusing to save a checkpoint at step {step}: non-finite weights {bad[:10]}")
    payload = {
        "format": CHECKPOINT_FORMAT,
        "epoch": epoch,
        "epoch_complete": complete,
        "batch_in_epoch": batch,
        "step": step,
        "model": state,
        "optimizer": optimizer.state_dict(),
        "scheduler": scheduler.state_dict(),
        "config": to_plain(model.config),
        "train_config": to_plain(train_config),
        "rng": get_rng_state(),
        **(extra or {}),
    }
    return with_checksum(payload)


def stale_temporaries(folder: Union[str, os.PathLike]) -> list[Path]:
    """Temporary files a killed save of the trainer left in ``folder`` (``.model_*.ckpt.{token}.partial``, ...)."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if _TEMPORARY.match(p.name) and p.is_file() and not p.is_symlink())


def atomic_save(payload: Mapping[str, Any], path: Union[str, os.PathLike], force: bool = False) -> Path:
    """``torch.save`` through :func:`~mvsblocks.io.atomic_file`: temporary file, fsync, rename, folder fsync.

    Raises:
        FileExistsError: ``path`` exists and ``force`` is False.
        IsADirectoryError, NotARegularFileError: ``path`` is a folder, a FIFO, a device node or a socket
            (never replaced, ``force`` or not; :func:`mvsblocks.io.atomic.check_file_target`).
    """
    path = Path(path)
    if path.exists() and not force:
        raise FileExistsError(f"checkpoint {path} already exists; pass --force (force=True) to overwrite it")
    with atomic_file(path, overwrite=force, sync_folder=True) as temporary, open(temporary, "xb") as handle:
        torch.save(dict(payload), handle)  # a Python file: a failed write is an OSError (ENOSPC), not torch's
    return path


def get_rng_state() -> dict[str, Any]:
    """Python, NumPy, torch (and CUDA) RNG states as plain types and tensors."""
    _, keys, pos, has_gauss, cached = np.random.get_state()
    version, internal, gauss_next = random.getstate()
    return {
        "torch": torch.get_rng_state(),
        "cuda": list(torch.cuda.get_rng_state_all()) if torch.cuda.is_available() else [],
        "numpy": {
            "keys": torch.from_numpy(np.asarray(keys, dtype=np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached_gaussian": float(cached),
        },
        "python": [int(version), [int(v) for v in internal], gauss_next],
    }


def set_rng_state(state: Mapping[str, Any]) -> None:
    """Restore what :func:`get_rng_state` returned."""
    torch.set_rng_state(state["torch"].cpu())
    cuda = state.get("cuda") or []
    if cuda and torch.cuda.is_available() and len(cuda) == torch.cuda.device_count():
        torch.cuda.set_rng_state_all([s.cpu() for s in cuda])
    np_state = state["numpy"]
    np.random.set_state(
        (
            "MT19937",
            np_state["keys"].numpy().astype(np.uint32),
            int(np_state["pos"]),
            int(np_state["has_gauss"]),
            float(np_state["cached_gaussian"]),
        )
    )
    version, internal, gauss_next = state["python"]
    random.setstate((int(version), tuple(int(v) for v in internal), gauss_next))


def read_training_checkpoint(
    path: Union[str, os.PathLike], map_location: Any = "cpu", mmap: bool = False
) -> dict[str, Any]:
    """Read a checkpoint written by the trainer (``weights_only=True``), verify it and check it can be resumed.

    ``path`` may be a run folder: its latest checkpoint is read. ``mmap=True`` maps the tensors instead
    of reading them (a non-zip file, ``torch.save(..., _use_new_zipfile_serialization=False)``,
    cannot be mapped: it is read whole). The ``sha256`` checksum is verified (a checkpoint without one, from an older
    version, loads with a ``UserWarning``).

    Raises:
        FileNotFoundError: no such file (or no checkpoint in the folder).
        ValueError: not a resumable trainer checkpoint (missing entries are named), or a corrupted one
            (its content does not match its checksum); the message names the file.
    """
    path = Path(path)
    if path.is_dir():
        path = latest_checkpoint(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint to resume from not found: {path}")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True, mmap=mmap and zipfile.is_zipfile(path))
    except Exception as error:
        raise ValueError(f"{path} is not a loadable torch checkpoint (weights_only=True): {error}") from error
    required = ("epoch", "step", "model", "optimizer", "scheduler", "config", "train_config")
    missing = [k for k in required if not isinstance(payload, Mapping) or k not in payload]
    if missing:
        raise ValueError(
            f"{path} cannot be resumed: it lacks {missing}, so it is no checkpoint of mvsblocks train (an official "
            f"or weights-only checkpoint?); start a new run from its weights with --init-weights {path}, or load "
            "it with mvsblocks.models.load_official_checkpoint"
        )
    verify_checksum(payload, str(path))
    payload = dict(payload)
    payload["path"] = str(path)
    return payload


def pending_checkpoints(folder: Path, after: Optional[tuple[int, int]]) -> list[Path]:
    """Checkpoint files in ``folder`` newer than ``(epoch, step-key)`` (all of them when ``after`` is None)."""
    files = checkpoint_files(folder)
    if after is None:
        return files
    return [p for p in files if _sort_key(p) > after]


def position_key(epoch: int, complete: bool, step: int) -> tuple[int, int]:
    """The sort key of the checkpoint :func:`checkpoint_name` gives for this position."""
    return epoch, 1 << 62 if complete else step
