"""Official DDR-Net / CasMVSNet checkpoints: key mapping, safe loading, shipped weights.

The one place where official names meet the library's:

- ``feature.*`` ↔ ``feature.*`` (same FPN layout and names);
- ``cost_regularization.{k}.*`` ↔ ``stages.{k}.regularizer.*``;
- ``REM.{k}.*`` ↔ ``stages.{k}.rem.*``;
- a ``module.`` prefix (checkpoints saved from DistributedDataParallel) is stripped.

Checkpoint files are read with ``torch.load(..., weights_only=True)``: no arbitrary object is ever
unpickled from a downloaded file.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from importlib import resources
from typing import Any, Union

import torch

from mvsblocks._checks import check_choice
from mvsblocks.models.config import DDRNetConfig

__all__ = [
    "CheckpointError",
    "library_to_official_keys",
    "load_checkpoint_file",
    "load_official_checkpoint",
    "official_to_library_keys",
]

_TO_LIBRARY = [
    (re.compile(r"^cost_regularization\.(\d+)\."), r"stages.\1.regularizer."),
    (re.compile(r"^REM\.(\d+)\."), r"stages.\1.rem."),
]
_TO_OFFICIAL = [
    (re.compile(r"^stages\.(\d+)\.regularizer\."), r"cost_regularization.\1."),
    (re.compile(r"^stages\.(\d+)\.rem\."), r"REM.\1."),
]


class CheckpointError(ValueError):
    """A file or state dict that is not a loadable (official or mvsblocks) checkpoint."""


def _rename(state_dict: Mapping[str, Any], rules) -> dict[str, Any]:
    out = {}
    for key, value in state_dict.items():
        for pattern, repl in rules:
            key = pattern.sub(repl, key)
        out[key] = value
    return out


def official_to_library_keys(state_dict: Mapping[str, Any]) -> dict[str, Any]:
    """Rename official keys (``cost_regularization.k``, ``REM.k``, ``module.``) to the library's."""
    stripped = {k[len("module.") :] if k.startswith("module.") else k: v for k, v in state_dict.items()}
    return _rename(stripped, _TO_LIBRARY)


def library_to_official_keys(state_dict: Mapping[str, Any]) -> dict[str, Any]:
    """Rename library keys (``stages.k.regularizer``, ``stages.k.rem``) to the official ones."""
    return _rename(state_dict, _TO_OFFICIAL)


def load_checkpoint_file(path: Union[str, os.PathLike], map_location: Any = "cpu") -> dict[str, Any]:
    """Read a checkpoint file safely (``weights_only=True``) and return its model state dict.

    Accepts ``{'epoch', 'model', 'optimizer'}`` files (official and ``mvsblocks train``), ``{'model': ...}``
    and bare state dicts.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"checkpoint file not found: {path}")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as error:  # pickle refusals, truncated files, non-torch files
        raise CheckpointError(f"{path} is not a loadable torch checkpoint (weights_only=True): {error}") from error
    return _state_dict_of(payload, path)


def _state_dict_of(payload: Any, source: str) -> dict[str, Any]:
    if isinstance(payload, Mapping) and isinstance(payload.get("model"), Mapping):
        payload = payload["model"]
    if not isinstance(payload, Mapping) or not payload:
        raise CheckpointError(f"{source} holds no state dict (expected a dict of tensors or {{'model': ...}})")
    bad = [k for k, v in payload.items() if not isinstance(k, str) or not isinstance(v, torch.Tensor)]
    if bad:
        raise CheckpointError(f"{source} is not a state dict: entries {bad[:5]} are not tensors")
    return dict(payload)


def detect_kind(state_dict: Mapping[str, torch.Tensor]) -> str:
    """``"ddrnet"`` when the state dict has REM weights, else ``"casmvsnet"``."""
    keys = official_to_library_keys(state_dict)
    if not any(k.startswith("feature.") for k in keys) or not any(".regularizer." in k for k in keys):
        raise CheckpointError(
            "state dict has neither `feature.*` nor `cost_regularization.*` keys: not a DDR-Net/CasMVSNet model "
            f"(first keys: {list(state_dict)[:5]})"
        )
    return "ddrnet" if any(".rem." in k for k in keys) else "casmvsnet"


def _config_for(state_dict: Mapping[str, torch.Tensor], kind: str, **overrides: Any) -> DDRNetConfig:
    """An official-compatible config whose widths (and REM input depths) match the weights."""
    keys = official_to_library_keys(state_dict)
    num_stages = 1 + max(int(k.split(".")[1]) for k in keys if k.startswith("stages."))
    settings: dict[str, Any] = {}
    if "feature.conv0.0.conv.weight" in keys:
        settings["feature_channels"] = int(keys["feature.conv0.0.conv.weight"].shape[0])
    widths = [keys.get(f"stages.{k}.regularizer.conv0.conv.weight") for k in range(num_stages)]
    if all(w is not None for w in widths):
        settings["regularizer_channels"] = tuple(int(w.shape[0]) for w in widths)
    defaults = DDRNetConfig()
    hypotheses = list(defaults.num_hypotheses[:num_stages])
    hypotheses += [8] * (num_stages - len(hypotheses))
    for k in range(num_stages - 1):
        rem_in = keys.get(f"stages.{k}.rem.conv0.conv.weight")
        if rem_in is not None:
            hypotheses[k] = int(rem_in.shape[1])
    settings["num_hypotheses"] = tuple(hypotheses)
    if num_stages != defaults.num_stages:
        settings["interval_ratios"] = tuple(float(2 ** (num_stages - 1 - k)) for k in range(num_stages))
    settings.update(overrides)
    factory = DDRNetConfig.official_ddrnet if kind == "ddrnet" else DDRNetConfig.official_casmvsnet
    return factory(**settings)


def _load_strict(model: torch.nn.Module, state_dict: Mapping[str, torch.Tensor], source: str) -> None:
    expected = model.state_dict()
    given = official_to_library_keys(state_dict)
    missing = [k for k in expected if k not in given]
    unexpected = [k for k in given if k not in expected]
    shapes = [
        f"{k}: checkpoint {tuple(given[k].shape)} vs model {tuple(expected[k].shape)}"
        for k in expected
        if k in given and tuple(given[k].shape) != tuple(expected[k].shape)
    ]
    if missing or unexpected or shapes:
        parts = []
        if missing:
            parts.append(f"missing keys (first {min(5, len(missing))} of {len(missing)}): {missing[:5]}")
        if unexpected:
            parts.append(f"unexpected keys (first {min(5, len(unexpected))} of {len(unexpected)}): {unexpected[:5]}")
        if shapes:
            parts.append(f"shape mismatches (first {min(5, len(shapes))} of {len(shapes)}): {shapes[:5]}")
        raise CheckpointError(f"{source} does not match the model; " + "; ".join(parts))
    model.load_state_dict(given, strict=True)


def load_official_checkpoint(
    path_or_state_dict: Union[str, os.PathLike, Mapping[str, torch.Tensor]],
    kind: str = "auto",
    map_location: Any = "cpu",
    **config_overrides: Any,
):
    """A :class:`DDRNet` configured to reproduce an official DDR-Net or CasMVSNet checkpoint.

    Args:
        path_or_state_dict: a checkpoint file (``{'epoch', 'model', 'optimizer'}``), or a state dict.
        kind: ``"auto"`` (REM weights present → DDR-Net), ``"ddrnet"`` or ``"casmvsnet"``. A CasMVSNet
            checkpoint gives a DDRNet with the fixed sampler, which is CasMVSNet.
        map_location: passed to :func:`torch.load`.
        **config_overrides: :class:`DDRNetConfig` fields to change (e.g. ``num_hypotheses``).

    Returns:
        The model in eval mode.

    Raises:
        FileNotFoundError: the file does not exist.
        CheckpointError: not a checkpoint, or its keys/shapes do not match (the first ones are named).

    Example:
        >>> from mvsblocks.models import DDRNet
        >>> sd = DDRNet(DDRNetConfig.official_ddrnet()).official_state_dict()
        >>> load_official_checkpoint(sd).config.sampler
        'learned'
    """
    from mvsblocks.models.ddrnet import DDRNet

    check_choice(kind, "kind", ("auto", "ddrnet", "casmvsnet"))
    if isinstance(path_or_state_dict, Mapping):
        source = "state dict"
        state_dict = _state_dict_of(path_or_state_dict, source)
    else:
        source = os.fspath(path_or_state_dict)
        state_dict = load_checkpoint_file(source, map_location)
    detected = detect_kind(state_dict)
    kind = detected if kind == "auto" else kind
    model = DDRNet(_config_for(state_dict, kind, **config_overrides))
    _load_strict(model, state_dict, source)
    return model.eval()


def load_shipped_weights(name: str, map_location: Any = "cpu"):
    """Load a checkpoint that ships inside the package (``mvsblocks/weights/{name}.pt``)."""
    from mvsblocks.models.ddrnet import DDRNet

    folder = resources.files("mvsblocks").joinpath("weights")
    available = sorted(p.name[:-3] for p in folder.iterdir() if p.name.endswith(".pt")) if folder.is_dir() else []
    if name not in available:
        raise ValueError(f"no shipped weights named {name!r}; available: {available}")
    with resources.as_file(folder.joinpath(f"{name}.pt")) as path:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    config = DDRNetConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in payload["config"].items()})
    model = DDRNet(config)
    _load_strict(model, payload["model"], f"shipped weights {name!r}")
    return model.eval()
