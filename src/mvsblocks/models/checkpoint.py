"""Checkpoint files: safe reading, and strict loading into a model with the mismatches named.

Checkpoint files are read with ``torch.load(..., weights_only=True)``: no arbitrary object is ever
unpickled from a downloaded file. Zip-format files (torch >= 1.6) are memory-mapped (``mmap=True``), so
reading one allocates nothing until a tensor is copied; legacy files (the official checkpoints, saved
under torch < 1.6) are read whole, bounded by the file's size. Before anything is copied into a model
the state dict is checked against the model's own keys, shapes and dtype kinds, and its floating
tensors must be finite. Official key names are accepted everywhere (:mod:`mvsblocks.models.official_keys`).
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Mapping
from typing import Any, Union

import torch
from torch import nn

from mvsblocks.io.checksum import CHECKSUM_KEY, verify_checksum
from mvsblocks.models.official_keys import official_to_library_keys

__all__ = [
    "MAX_ENTRIES",
    "CheckpointError",
    "check_state_dict",
    "load_checkpoint_file",
    "load_state_dict_strict",
    "state_dict_of",
]

#: a state dict with more entries than this is refused before its keys are even renamed
MAX_ENTRIES = 20_000


class CheckpointError(ValueError):
    """A file or state dict that is not a loadable (official or mvsblocks) checkpoint."""


def load_checkpoint_file(path: Union[str, os.PathLike], map_location: Any = "cpu") -> dict[str, Any]:
    """Read a checkpoint file safely (``weights_only=True``, memory-mapped) and return its model state dict.

    Accepts ``{'epoch', 'model', 'optimizer'}`` files (official and ``mvsblocks train``), ``{'model': ...}``
    and bare state dicts.

    Raises:
        FileNotFoundError: no such file.
        CheckpointError: not a torch checkpoint, no state dict in it, or (for files written by
            ``mvsblocks train``, which carry a SHA-256 of their content) a content that does not match it.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"checkpoint file not found: {path}")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True, mmap=zipfile.is_zipfile(path))
    except Exception as error:  # pickle refusals, truncated files, non-torch files
        raise CheckpointError(f"{path} is not a loadable torch checkpoint (weights_only=True): {error}") from error
    if isinstance(payload, Mapping) and CHECKSUM_KEY in payload:
        try:
            verify_checksum(payload, path)
        except ValueError as error:
            raise CheckpointError(str(error)) from error
    return state_dict_of(payload, path)


def state_dict_of(payload: Any, source: str) -> dict[str, Any]:
    """The model state dict inside ``payload`` (``{'model': sd, ...}`` or ``sd`` itself), checked.

    Raises:
        CheckpointError: ``payload`` holds no dict of dense tensors (a ``model`` entry that is no dict is
            named as such), or more than :data:`MAX_ENTRIES` (``source`` names it in the message).
    """
    if isinstance(payload, Mapping) and "model" in payload:
        if not isinstance(payload["model"], Mapping):
            kind = "None" if payload["model"] is None else f"a {type(payload['model']).__name__}"
            raise CheckpointError(
                f"{source}: its `model` entry is {kind}, not a state dict (a dict of parameter names to tensors)"
            )
        payload = payload["model"]
    if not isinstance(payload, Mapping) or not payload:
        raise CheckpointError(f"{source} holds no state dict (expected a dict of tensors or {{'model': ...}})")
    if len(payload) > MAX_ENTRIES:
        raise CheckpointError(f"{source} holds {len(payload)} entries, more than any model here ({MAX_ENTRIES})")
    bad = [
        k
        for k, v in payload.items()
        if not isinstance(k, str) or not isinstance(v, torch.Tensor) or v.layout != torch.strided
    ]
    if bad:
        raise CheckpointError(f"{source} is not a state dict: entries {bad[:5]} are not dense tensors")
    return dict(payload)


def _kind(dtype: torch.dtype) -> str:
    if dtype.is_complex:
        return "complex"
    if dtype.is_floating_point:
        return "floating"
    return "bool" if dtype == torch.bool else "integer"


def _mismatches(expected: Mapping[str, torch.Tensor], given: Mapping[str, torch.Tensor]) -> list[str]:
    missing = [k for k in expected if k not in given]
    unexpected = [k for k in given if k not in expected]
    common = [k for k in expected if k in given]
    shapes = [
        f"{k}: checkpoint {tuple(given[k].shape)} vs model {tuple(expected[k].shape)}"
        for k in common
        if tuple(given[k].shape) != tuple(expected[k].shape)
    ]
    dtypes = [
        f"{k}: checkpoint {given[k].dtype} vs model {expected[k].dtype}"
        for k in common
        if _kind(given[k].dtype) != _kind(expected[k].dtype)
    ]
    parts = []
    groups = (("missing keys", missing), ("unexpected keys", unexpected), ("shape mismatches", shapes))
    for name, items in (*groups, ("dtype mismatches", dtypes)):
        if items:
            parts.append(f"{name} (first {min(5, len(items))} of {len(items)}): {items[:5]}")
    return parts


def check_state_dict(expected: Mapping[str, torch.Tensor], state_dict: Mapping[str, torch.Tensor], source: str) -> None:
    """Raise unless ``state_dict`` (library names) has exactly the keys, shapes and dtype kinds of ``expected``.

    Only metadata is compared, so ``expected`` may be a model's state dict on the ``meta`` device; the
    floating tensors of ``state_dict`` must also be finite.

    Raises:
        CheckpointError: naming the first mismatching keys, shapes, dtypes or non-finite tensors.
    """
    parts = _mismatches(expected, state_dict)
    if parts:
        raise CheckpointError(f"{source} does not match the model; " + "; ".join(parts))
    for key, value in state_dict.items():
        if value.is_floating_point() and value.device.type != "meta" and not bool(torch.isfinite(value).all()):
            raise CheckpointError(f"{source}: `{key}` holds NaN or inf")


def load_state_dict_strict(model: nn.Module, state_dict: Mapping[str, torch.Tensor], source: str) -> None:
    """``model.load_state_dict`` (official names accepted), after :func:`check_state_dict` passed.

    Raises:
        CheckpointError: missing or unexpected keys, shape or dtype mismatches, non-finite weights.
    """
    given = official_to_library_keys(state_dict)
    check_state_dict(model.state_dict(), given, source)
    model.load_state_dict(given, strict=True)
