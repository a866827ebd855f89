"""Checkpoint files: safe reading, and strict loading into a model with the mismatches named.

Checkpoint files are read with ``torch.load(..., weights_only=True)``: no arbitrary object is ever
unpickled from a downloaded file. Official key names are accepted everywhere
(:mod:`mvsblocks.models.official_keys`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any, Union

import torch
from torch import nn

from mvsblocks.models.official_keys import official_to_library_keys

__all__ = ["CheckpointError", "load_checkpoint_file", "load_state_dict_strict", "state_dict_of"]


class CheckpointError(ValueError):
    """A file or state dict that is not a loadable (official or mvsblocks) checkpoint."""


def load_checkpoint_file(path: Union[str, os.PathLike], map_location: Any = "cpu") -> dict[str, Any]:
    """Read a checkpoint file safely (``weights_only=True``) and return its model state dict.

    Accepts ``{'epoch', 'model', 'optimizer'}`` files (official and ``mvsblocks train``), ``{'model': ...}``
    and bare state dicts.

    Raises:
        FileNotFoundError: no such file.
        CheckpointError: not a torch checkpoint, or no state dict in it.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"checkpoint file not found: {path}")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as error:  # pickle refusals, truncated files, non-torch files
        raise CheckpointError(f"{path} is not a loadable torch checkpoint (weights_only=True): {error}") from error
    return state_dict_of(payload, path)


def state_dict_of(payload: Any, source: str) -> dict[str, Any]:
    """The model state dict inside ``payload`` (``{'model': sd, ...}`` or ``sd`` itself), checked.

    Raises:
        CheckpointError: ``payload`` holds no dict of tensors (``source`` names it in the message).
    """
    if isinstance(payload, Mapping) and isinstance(payload.get("model"), Mapping):
        payload = payload["model"]
    if not isinstance(payload, Mapping) or not payload:
        raise CheckpointError(f"{source} holds no state dict (expected a dict of tensors or {{'model': ...}})")
    bad = [k for k, v in payload.items() if not isinstance(k, str) or not isinstance(v, torch.Tensor)]
    if bad:
        raise CheckpointError(f"{source} is not a state dict: entries {bad[:5]} are not tensors")
    return dict(payload)


def load_state_dict_strict(model: nn.Module, state_dict: Mapping[str, torch.Tensor], source: str) -> None:
    """``model.load_state_dict`` (official names accepted) that names the first mismatching keys and shapes.

    Raises:
        CheckpointError: missing or unexpected keys, or shape mismatches.
    """
    expected = model.state_dict()
    given = official_to_library_keys(state_dict)
    missing = [k for k in expected if k not in given]
    unexpected = [k for k in given if k not in expected]
    shapes = [
        f"{k}: checkpoint {tuple(given[k].shape)} vs model {tuple(expected[k].shape)}"
        for k in expected
        if k in given and tuple(given[k].shape) != tuple(expected[k].shape)
    ]
    parts = []
    for name, items in (("missing keys", missing), ("unexpected keys", unexpected), ("shape mismatches", shapes)):
        if items:
            parts.append(f"{name} (first {min(5, len(items))} of {len(items)}): {items[:5]}")
    if parts:
        raise CheckpointError(f"{source} does not match the model; " + "; ".join(parts))
    model.load_state_dict(given, strict=True)
