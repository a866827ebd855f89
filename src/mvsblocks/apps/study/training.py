"""One training run of the study: a variant at a seed, under the study's equal budget, resumable.

The runs live in ``<out>/runs/<variant>-seed<seed>/``, ordinary ``mvsblocks train`` run folders. Every run
starts from the same backbone (:func:`initial_state`): the feature net and the three 3D U-Nets of
``init`` (by default the shipped ``synthetic-v1``); what the variant adds (REM for the learned range) is
initialised from the run's seed. A run interrupted after its first epoch resumes from its last
checkpoint; one interrupted before it restarts (its folder holds no checkpoint yet).

Example:
    >>> from mvsblocks.apps.study.config import StudyConfig
    >>> train_config(StudyConfig(out="s", steps=40), "rem", 1).model.refined_loss_weights
    (0.0, 0.0)
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Optional

import torch

from mvsblocks.apps.study.config import StudyConfig
from mvsblocks.apps.study.variants import variant_config
from mvsblocks.apps.training import METRICS_FILE, TrainConfig, train
from mvsblocks.apps.training.checkpoint import checkpoint_files, latest_checkpoint
from mvsblocks.apps.training.initial_weights import read_initial_weights
from mvsblocks.apps.training.loop import Progress
from mvsblocks.models import DDRNet
from mvsblocks.models.config import DDRNetConfig

__all__ = ["initial_state", "run_name", "train_config", "train_run"]


def run_name(variant: str, seed: int) -> str:
    """The run folder's name, ``<variant>-seed<seed>``."""
    return f"{variant}-seed{seed}"


def train_config(config: StudyConfig, variant: str, seed: int, **changes: Any) -> TrainConfig:
    """The :class:`TrainConfig` of one run (``changes``: ``out``, ``resume``, ``init_weights``, ``force``)."""
    folder = {} if config.synthetic else {"resize": (config.height, config.width), "layout": config.layout}
    scenes = {"scenes": config.scenes} if config.synthetic else {}
    return TrainConfig(
        model=variant_config(variant, DDRNetConfig()),
        data=config.data,
        train_size=config.train_size,
        val_size=0,
        val_every=0,
        data_seed=config.data_seed,
        height=config.height,
        width=config.width,
        views=config.views,
        num_depth=config.num_depth,
        epochs=config.epochs,
        batch_size=config.batch_size,
        lr=config.lr,
        seed=seed,
        device=config.device,
        **scenes,
        **folder,
        **changes,
    )


def initial_state(config: StudyConfig, variant: str, seed: int) -> dict[str, torch.Tensor]:
    """The run's initial weights: ``init``'s backbone, the rest drawn from ``seed``.

    The backbone is every parameter and buffer of the fixed-range model (the feature net and the 3D
    U-Nets); with ``init == "none"`` everything is drawn from ``seed``.

    Raises:
        ValueError: ``init`` lacks a backbone key or has one of another shape.
    """
    model_config = variant_config(variant, DDRNetConfig())
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        state = DDRNet(model_config).state_dict()
    if config.init == "none":
        return state
    source = read_initial_weights(config.init).state_dict
    for key in DDRNet(model_config.replace(sampler="fixed", refined_loss_weights=())).state_dict():
        if key not in source or source[key].shape != state[key].shape:
            raise ValueError(f"`init` {config.init!r}: its weights have no backbone entry {key!r} of the model's shape")
        state[key] = source[key].clone()
    return state


def _epoch_seconds(run_dir: Path) -> float:
    """The training time of a run folder: the sum of its epochs' ``time_s`` in ``metrics.jsonl``."""
    path = run_dir / METRICS_FILE
    if not path.is_file():
        return 0.0
    lines = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return float(sum(record.get("time_s", 0.0) for record in lines))


def train_run(
    config: StudyConfig, variant: str, seed: int, progress: Optional[Progress] = None
) -> tuple[DDRNet, dict[str, Any]]:
    """Train (or resume) one run; ``(the model in eval mode, {"steps", "train_s", "checkpoint"})``."""
    root = Path(str(config.out))
    run_dir = root / "runs" / run_name(variant, seed)
    if checkpoint_files(run_dir) if run_dir.is_dir() else []:
        changes: dict[str, Any] = {"resume": str(latest_checkpoint(run_dir))}
    else:
        init = root / "init" / f"{run_name(variant, seed)}.pt"
        init.parent.mkdir(parents=True, exist_ok=True)
        torch.save(initial_state(config, variant, seed), init)
        changes = {"init_weights": str(init), "force": run_dir.is_dir()}  # a folder without checkpoint: restart
    result = train(train_config(config, variant, seed, out=str(run_dir), **changes), progress)
    checkpoint = result.checkpoint if result.checkpoint is not None else latest_checkpoint(run_dir)  # resumed, done
    summary = {"steps": result.step, "train_s": round(_epoch_seconds(run_dir), 1), "checkpoint": str(checkpoint)}
    return result.model.eval(), summary
