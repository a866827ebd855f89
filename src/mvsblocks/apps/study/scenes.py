"""The evaluation scenes of ``mvsblocks study``: held-out realistic synthetic scenes, or a folder's items.

Synthetic scenes are drawn by :class:`~mvsblocks.synthetic.RealisticMVSDataset` with the panel's
``mixed`` condition (:data:`~mvsblocks.synthetic.CONDITIONS`), held-out textures and a seed that
training never uses; each keeps its :class:`~mvsblocks.synthetic.SyntheticSample` (all the views'
cameras and the exact surface points) for fusion. A dataset folder gives the validation items of the
trainer's split (:func:`mvsblocks.apps.training.data.build_datasets`), which have depth maps but no
ground-truth cloud.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Optional

import torch
from torch.utils.data import default_collate

from mvsblocks.apps.study.config import StudyConfig
from mvsblocks.geometry import Cameras
from mvsblocks.synthetic import CONDITIONS, RealisticMVSDataset, SyntheticSample, sample_to_casmvsnet

__all__ = ["EvalScene", "batch_cameras", "scene_inputs", "study_scenes"]


class EvalScene(NamedTuple):
    """One evaluation scene.

    Attributes:
        batch: the collated CasMVSNet batch of size 1 (``imgs (1, V, 3, H, W)``, ``proj_matrices``,
            ``depth_values (1, D0)``, ``depth`` and ``mask`` per stage).
        sample: the synthetic sample (``None`` for folder items: no fusion, no cloud metrics).
    """

    batch: dict[str, Any]
    sample: Optional[SyntheticSample]


def batch_cameras(batch: dict[str, Any]) -> tuple[torch.Tensor, torch.Tensor]:
    """``K (V, 3, 3)`` and world→camera ``E (V, 4, 4)`` at full resolution, from a batch of size 1."""
    proj = batch["proj_matrices"]["stage3"][0]
    return proj[:, 1, :3, :3].clone(), proj[:, 0].clone()


def scene_inputs(batch: dict[str, Any], device: torch.device) -> tuple[torch.Tensor, Cameras, torch.Tensor]:
    """The network's inputs of a batch of size 1 on ``device``: ``imgs (1, V, 3, H, W)``, cameras, ``(1, D0)``."""
    K, E = batch_cameras(batch)
    cameras = Cameras(K[None].to(device), E[None].to(device))
    return batch["imgs"].to(device), cameras, batch["depth_values"].to(device)


def _synthetic(config: StudyConfig) -> list[EvalScene]:
    data = RealisticMVSDataset(
        config.eval_scenes,
        seed=config.eval_seed,
        split=config.eval_split,
        num_views=config.views,
        height=config.eval_height,
        width=config.eval_width,
        num_depth=config.num_depth,
        realism=CONDITIONS["mixed"],
    )
    scenes = []
    for index in range(len(data)):
        sample = data.sample(index, with_points=True)
        scenes.append(EvalScene(default_collate([sample_to_casmvsnet(sample)]), sample))
    return scenes


def _folder(config: StudyConfig) -> list[EvalScene]:
    from mvsblocks.apps.study.runs import train_config  # the trainer's view of the folder (runs imports this module)
    from mvsblocks.apps.training.data import build_datasets

    _, val = build_datasets(train_config(config, config.variants[0], config.seeds[0]))
    if len(val) == 0:
        raise ValueError(f"`data` {config.data}: the validation split is empty, nothing to evaluate")
    count = min(config.eval_scenes, len(val))
    return [EvalScene(default_collate([val[index]]), None) for index in range(count)]


def study_scenes(config: StudyConfig) -> list[EvalScene]:
    """The scenes every run is evaluated on (the same for every variant and seed)."""
    return _synthetic(config) if config.synthetic else _folder(config)
