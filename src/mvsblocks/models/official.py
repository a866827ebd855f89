"""Official DDR-Net / CasMVSNet checkpoints: which kind, which config, and the model that reproduces them."""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any, Union

import torch

from mvsblocks._checks import check_choice
from mvsblocks.models.checkpoint import CheckpointError, load_checkpoint_file, load_state_dict_strict, state_dict_of
from mvsblocks.models.config import DDRNetConfig
from mvsblocks.models.ddrnet import DDRNet
from mvsblocks.models.official_keys import official_to_library_keys

__all__ = ["KINDS", "detect_kind", "load_official_checkpoint", "official_config_for"]

#: what :func:`load_official_checkpoint` accepts as ``kind``
KINDS = ("auto", "ddrnet", "casmvsnet")


def detect_kind(state_dict: Mapping[str, torch.Tensor]) -> str:
    """``"ddrnet"`` when the state dict has REM weights, else ``"casmvsnet"``.

    Raises:
        CheckpointError: neither FPN nor regulariser weights (not a DDR-Net/CasMVSNet model).
    """
    keys = official_to_library_keys(state_dict)
    if not any(k.startswith("feature.") for k in keys) or not any(".regularizer." in k for k in keys):
        raise CheckpointError(
            "state dict has neither `feature.*` nor `cost_regularization.*` keys: not a DDR-Net/CasMVSNet model "
            f"(first keys: {list(state_dict)[:5]})"
        )
    return "ddrnet" if any(".rem." in k for k in keys) else "casmvsnet"


def official_config_for(state_dict: Mapping[str, torch.Tensor], kind: str, **overrides: Any) -> DDRNetConfig:
    """An official-compatible config whose widths (and REM input depths) match the weights.

    Args:
        state_dict: official or library key names.
        kind: ``"ddrnet"`` or ``"casmvsnet"``.
        **overrides: :class:`DDRNetConfig` fields to change.
    """
    check_choice(kind, "kind", KINDS[1:])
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


def load_official_checkpoint(
    path_or_state_dict: Union[str, os.PathLike, Mapping[str, torch.Tensor]],
    kind: str = "auto",
    map_location: Any = "cpu",
    **config_overrides: Any,
) -> DDRNet:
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
        >>> sd = DDRNet(DDRNetConfig.official_ddrnet()).official_state_dict()
        >>> load_official_checkpoint(sd).config.sampler
        'learned'
    """
    check_choice(kind, "kind", KINDS)
    if isinstance(path_or_state_dict, Mapping):
        source = "state dict"
        state_dict = state_dict_of(path_or_state_dict, source)
    else:
        source = os.fspath(path_or_state_dict)
        state_dict = load_checkpoint_file(source, map_location)
    detected = detect_kind(state_dict)
    kind = detected if kind == "auto" else kind
    model = DDRNet(official_config_for(state_dict, kind, **config_overrides))
    load_state_dict_strict(model, state_dict, source)
    return model.eval()
