"""The network a reconstruction runs: the shipped weights, an official checkpoint or a trained one.

A checkpoint file that stores its :class:`~mvsblocks.models.DDRNetConfig` (``"config"``, as
``mvsblocks train`` checkpoints and the shipped weights do) is built from that config; any other
(the official DDR-Net / CasMVSNet files, bare state dicts) goes through
:func:`~mvsblocks.models.load_official_checkpoint`, which infers the architecture from the weights.
"""

from __future__ import annotations

import logging
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Optional

import torch

from mvsblocks.apps.training import model_config_from_dict
from mvsblocks.models import (
    CheckpointError,
    DDRNet,
    load_checkpoint_file,
    load_official_checkpoint,
    load_state_dict_strict,
    shipped_weights,
)

__all__ = ["load_network", "resolve_device"]

logger = logging.getLogger(__name__)


def resolve_device(device: Optional[str]) -> torch.device:
    """``device`` as a :class:`torch.device`; ``None`` means CUDA when available, else the CPU.

    Raises:
        ValueError: a device name torch does not know.
    """
    if device is None:
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        return torch.device(device)
    except RuntimeError as error:
        raise ValueError(f"`device` {device!r} is not a torch device: {error}") from None


def _stored_config(path: Path) -> Optional[Mapping]:
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True, mmap=zipfile.is_zipfile(path))
    except Exception as error:  # not a torch file, or a pickle weights_only refuses
        raise CheckpointError(f"{path} is not a loadable torch checkpoint (weights_only=True): {error}") from error
    config = payload.get("config") if isinstance(payload, Mapping) else None
    return config if isinstance(config, Mapping) else None


def load_network(checkpoint: Optional[str], device: torch.device) -> DDRNet:
    """The network in eval mode on ``device``.

    Args:
        checkpoint: ``None`` for ``DDRNet.pretrained("synthetic")``, a shipped name
            (:func:`~mvsblocks.models.shipped_weights`, e.g. ``"synthetic-v1"`` to pin a version), else a
            checkpoint file. A file of that name wins over a shipped name.
        device: where the network runs.

    Raises:
        FileNotFoundError: the checkpoint does not exist.
        CheckpointError: (a ``ValueError``) the file is no loadable checkpoint, or its weights do not fit
            the architecture (naming the file).

    Example:
        >>> load_network(None, torch.device("cpu")).config.size_multiple
        32
    """
    if checkpoint is None:
        return DDRNet.pretrained("synthetic").to(device).eval()
    path = Path(checkpoint)
    if not path.is_file() and str(checkpoint) in shipped_weights():
        return DDRNet.pretrained(str(checkpoint)).to(device).eval()
    if not path.is_file():
        shipped = ", ".join(shipped_weights())
        raise FileNotFoundError(f"checkpoint file not found: {path} (`checkpoint`); the shipped weights are {shipped}")
    config = _stored_config(path)
    if config is None:
        logger.info("loading %s as an official DDR-Net/CasMVSNet checkpoint", path)
        return load_official_checkpoint(path).to(device).eval()
    model = DDRNet(model_config_from_dict(config, f"{path} `config`"))
    load_state_dict_strict(model, load_checkpoint_file(path), str(path))
    return model.to(device).eval()
