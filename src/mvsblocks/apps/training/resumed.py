"""The options of a resumed run, and the options a run records.

A resumed run continues the run its checkpoint belongs to: its data, their shapes, its optimisation, its
seed and its model are the checkpoint's own. An option among those that differs from the checkpoint's is
refused (naming each one, its stored value and the given one), whether it came from a flag, a ``--config``
file or the library's :class:`~mvsblocks.apps.training.TrainConfig`; so is another model configuration (see
:func:`mvsblocks.apps.training.state.build_state`). The options in
:data:`RESUMABLE_KEYS` (the epoch count, the validation frequency,
``skip_nonfinite``, ``sync_bn`` and the run-local ones) may change: they are applied, and recorded.

What a run records, in ``config.json`` and in every checkpoint's ``train_config`` alike, is
:func:`recorded_config`: its options without those of one invocation only (``resume``, ``force``), with the
run folder it writes to as ``out``, so that ``config.json`` still starts the same run afresh with ``--config``.

Example:
    >>> from mvsblocks.apps.training.config import TrainConfig
    >>> recorded_config(TrainConfig(resume="runs/a", force=True), Path("runs/a")).to_dict()["resume"] is None
    True
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Optional

from mvsblocks import settings
from mvsblocks.apps.training.config import RUN_LOCAL_KEYS, TrainConfig
from mvsblocks.validation import RangeError

__all__ = ["RESUMABLE_KEYS", "check_resumed_options", "recorded_config"]

#: Options a resumed run may change, besides :data:`~mvsblocks.apps.training.config.RUN_LOCAL_KEYS`: how long and
#: how it runs, not what it learns from. A resumed run applies and records them (``config.json`` and its
#: checkpoints); every other option (the data, its shapes, the optimisation, the seed, the model) must be the
#: checkpoint's own. ``epochs`` keeps the checkpoint's LR milestones (with a warning); ``init_weights`` has its
#: own rule (unset, or the one the run started from).
RESUMABLE_KEYS = RUN_LOCAL_KEYS | {"epochs", "val_every", "skip_nonfinite", "sync_bn", "init_weights"}

#: the options of :class:`TrainConfig` a resumed run must keep (the model's are compared on their own)
_KEPT_KEYS = frozenset(f.name for f in dataclasses.fields(TrainConfig)) - {"model"} - RESUMABLE_KEYS


def _stored_options(train_config: Any, source: str) -> dict[str, Any]:
    """The kept options a checkpoint's ``train_config`` (nested) stores, converted to field types."""
    if not isinstance(train_config, Mapping):
        return {}
    kept = {}
    for key, value in train_config.items():
        name = str(key).replace("-", "_")
        if name in _KEPT_KEYS:
            kept[name] = value
    return settings.coerce_fields(TrainConfig, kept, source)


def _same(name: str, stored: Any, given: Any) -> bool:
    if name == "data" and isinstance(stored, str) and isinstance(given, str) and "synthetic" not in (stored, given):
        return os.path.realpath(stored) == os.path.realpath(given)  # one folder, however it is written
    return stored == given


def _shown(value: Any) -> str:
    if value is None:
        return "unset"
    if isinstance(value, tuple):
        return " ".join(str(v) for v in value) if value else "empty"
    return str(value)


def _conflict_message(run: Path, changed: Sequence[tuple[str, Any, Any]]) -> str:
    if len(changed) == 1:
        name, stored, given = changed[0]
        whose = f"whose `{name}` is {_shown(stored)}; you passed {_shown(given)}: drop the flag"
    else:
        parts = [f"`{name}` is {_shown(stored)} (you passed {_shown(given)})" for name, stored, given in changed]
        whose = f"whose {', '.join(parts[:-1])} and {parts[-1]}: drop those flags"
    allowed = ", ".join(f"`{name}`" for name in ("epochs", "val_every", "skip_nonfinite", "sync_bn"))
    return (
        f"`resume` continues the run in {run}, {whose} or start a new run (`out`); a resumed run keeps its data, "
        f"optimisation, seed and model, and may change only {allowed} and the options of one invocation "
        "(`max_steps`, `device`, `num_workers`, `cache_mib`, `kernels`, `force`)"
    )


def check_resumed_options(config: TrainConfig, resume: Mapping[str, Any]) -> TrainConfig:
    """``config`` for resuming the checkpoint ``resume`` (:func:`~.checkpoint.read_training_checkpoint`).

    Options the checkpoint does not store (older versions) are not compared. An ``init_weights`` left unset
    takes the checkpoint's, so that the run keeps recording what it started from.

    Raises:
        RangeError: (a ``ValueError`` about ``resume``) an option outside :data:`RESUMABLE_KEYS` differs from the
            checkpoint's (the message names each, with both values), or the stored options are malformed.
    """
    path = Path(str(resume["path"]))
    stored = _stored_options(resume.get("train_config"), f"checkpoint {path} `train_config`")
    changed = [(name, value, getattr(config, name)) for name, value in stored.items()]
    changed = [item for item in changed if not _same(*item)]
    if changed:
        raise RangeError(_conflict_message(path.parent, changed), argument="resume", got=[c[0] for c in changed])
    train_config = resume.get("train_config")
    started = train_config.get("init_weights") if isinstance(train_config, Mapping) else None
    if config.init_weights is None and isinstance(started, str) and started:
        config = config.replace(init_weights=started)
    return config


def recorded_config(config: TrainConfig, run_dir: Optional[Path]) -> TrainConfig:
    """What a run records of ``config``: ``resume`` and ``force`` cleared, ``out`` the run folder written to."""
    out = config.out if config.out is not None or run_dir is None else str(run_dir)
    return config.replace(resume=None, force=False, out=out)
