"""``init_weights`` (``--init-weights``): the model weights a new run starts from.

The source is the name of weights shipped in the package (:func:`mvsblocks.models.shipped_weights`, e.g.
``synthetic-v1``; a name wins over a file of the same name, write ``./synthetic`` for the file) or a
checkpoint file: an ``mvsblocks train`` checkpoint (a run folder means its latest one), a
``{"config", "model"}`` file like the shipped ones, or a file without a ``config`` (an official DDR-Net /
CasMVSNet checkpoint, a bare state dict). Only the model's weights are taken; the optimiser, the LR
schedule, the step counter and the RNG start afresh (continuing all of them is ``resume``).

The weights must fit the run's model: the same keys and shapes (the architecture), checked before
anything is copied. A refusal names ``--init-weights``, the model fields whose stored value differs (when
the file stores its config) and the first mismatching keys. Fields that leave the parameters unchanged
(e.g. ``range_scale``, the loss weights, the last stage's ``D``) may differ: such weights are loaded, and a
warning names the differences.

Example:
    >>> from mvsblocks.models import DDRNet
    >>> weights = read_initial_weights("synthetic-v1")
    >>> weights.description, config_differences(weights.config, DDRNet().config)
    ("shipped weights 'synthetic-v1'", [])
"""

from __future__ import annotations

import dataclasses
import logging
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple, Optional

import torch
from torch import nn

from mvsblocks.apps.training.checkpoint import latest_checkpoint, model_config_from_dict
from mvsblocks.models import (
    CheckpointError,
    DDRNet,
    DDRNetConfig,
    load_checkpoint_file,
    load_state_dict_strict,
    shipped_weights,
)
from mvsblocks.validation import RangeError

__all__ = ["InitialWeights", "config_differences", "load_initial_weights", "read_initial_weights"]

logger = logging.getLogger("mvsblocks.train")


class InitialWeights(NamedTuple):
    """The weights :func:`read_initial_weights` found.

    Attributes:
        source: the ``init_weights`` value as given.
        description: what was read, for messages (``shipped weights 'synthetic-v1'``, or the file's path).
        config: the model configuration stored with the weights (``None``: the file stores none).
        state_dict: the model's state dict (official key names accepted).
    """

    source: str
    description: str
    config: Optional[DDRNetConfig]
    state_dict: dict[str, torch.Tensor]


def config_differences(stored: Any, current: Any, labels: tuple[str, str] = ("checkpoint", "now")) -> list[str]:
    """``"field: checkpoint X vs now Y"`` for each field of the dataclass ``current`` that ``stored`` sets otherwise.

    ``labels`` name the two sides (``stored``'s first).
    """
    return [
        f"{f.name}: {labels[0]} {getattr(stored, f.name)!r} vs {labels[1]} {getattr(current, f.name)!r}"
        for f in dataclasses.fields(current)
        if getattr(stored, f.name) != getattr(current, f.name)
    ]


def _stored_config(path: Path) -> Optional[Mapping[str, Any]]:
    """The ``config`` entry of a checkpoint file that :func:`load_checkpoint_file` has read (``None``: none)."""
    payload = torch.load(path, map_location="cpu", weights_only=True, mmap=zipfile.is_zipfile(path))
    config = payload.get("config") if isinstance(payload, Mapping) else None
    return config if isinstance(config, Mapping) else None


def read_initial_weights(source: str) -> InitialWeights:
    """Read the weights ``source`` names (shipped weights, a checkpoint file or a run folder) on the CPU.

    The global RNG states are left as they were, so a run's random draws do not depend on ``source``.

    Raises:
        FileNotFoundError: neither shipped weights of that name nor a file (the shipped names are listed).
        ValueError: not a loadable checkpoint (:class:`~mvsblocks.models.CheckpointError`), a corrupted
            trainer checkpoint, or a stored ``config`` that is no :class:`DDRNetConfig`.
    """
    shipped = shipped_weights()
    if source in shipped:
        with torch.random.fork_rng(devices=[]):  # building the model draws (then replaces) initial weights
            model = DDRNet.pretrained(source)
        return InitialWeights(source, f"shipped weights {source!r}", model.config, model.state_dict())
    path = Path(source)
    if path.is_dir():
        path = latest_checkpoint(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"--init-weights {source!r}: no shipped weights of that name (available: {', '.join(shipped)}) "
            "and no such checkpoint file"
        )
    state_dict = load_checkpoint_file(path)
    stored = _stored_config(path)
    config = model_config_from_dict(stored, f"{path} `config`") if stored is not None else None
    return InitialWeights(source, str(path), config, state_dict)


def load_initial_weights(model: nn.Module, source: str) -> InitialWeights:
    """Copy the weights ``source`` names (:func:`read_initial_weights`) into ``model`` (a :class:`DDRNet`).

    Raises:
        FileNotFoundError: see :func:`read_initial_weights`.
        ValueError: unreadable weights, or (a :class:`~mvsblocks.validation.RangeError` about ``init_weights``,
            which the command reports after ``--init-weights``) weights of another architecture than ``model``'s:
            the message names the model fields that differ and the mismatching keys or shapes.
    """
    weights = read_initial_weights(source)
    differences = config_differences(weights.config, model.config) if weights.config is not None else []
    try:
        load_state_dict_strict(model, weights.state_dict, weights.description)
    except CheckpointError as error:
        fields = f" (their model config differs in {'; '.join(differences)})" if differences else ""
        raise RangeError(
            f"`init_weights` {source!r}: the weights do not fit the run's model{fields}; {error}. "
            "Pass the model options of those weights, or other weights",
            argument="init_weights",
            got=source,
        ) from None
    if differences:
        logger.warning(
            "--init-weights %r: loaded into a model configured otherwise (%s)", source, "; ".join(differences)
        )
    return weights
