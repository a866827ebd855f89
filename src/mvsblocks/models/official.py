"""Official DDR-Net / CasMVSNet checkpoints: which kind, which config, and the model that reproduces them.

What the weights reveal, and what they do not:

- the stage count, the FPN width and the regulariser widths (from the weight shapes);
- for DDR-Net, ``D_k`` of every stage followed by a REM (its input channels), i.e. all but the last;
- nothing about the last DDR-Net stage's ``D`` nor any CasMVSNet ``D`` (the regularisers take feature
  channels, not hypotheses). Those default to the official ``--ndepths 48,32,8`` (8 for a last stage
  beyond three); pass ``num_hypotheses=`` when the checkpoint was trained otherwise. An explicit value
  that contradicts what the weights reveal is an error, never a silent mismatch.

The released weights were trained under torch < 1.3, whose ``grid_sample`` had ``align_corners=True``
semantics: ``grid_sample="trained"`` (the default) reproduces them; ``"torch>=1.3"`` reproduces the
official scripts run on a newer torch, which samples half a pixel off (``align_corners=False``).
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from typing import Any, Union

import torch

from mvsblocks.models.checkpoint import CheckpointError, check_state_dict, load_checkpoint_file, state_dict_of
from mvsblocks.models.config import DDRNetConfig
from mvsblocks.models.ddrnet import DDRNet
from mvsblocks.models.official_keys import official_to_library_keys
from mvsblocks.validation import check_choice

__all__ = ["detect_kind", "load_official_checkpoint", "official_config_for"]

#: what :func:`load_official_checkpoint` accepts as ``kind``
KINDS = ("auto", "ddrnet", "casmvsnet")
#: ``grid_sample`` setting → the warp's ``align_corners``
GRID_SAMPLE = {"trained": True, "torch>=1.3": False}
#: sanity bounds on what a state dict may imply, checked before any model is built
MAX_STAGES, MAX_WIDTH, MAX_HYPOTHESES = 6, 1024, 1024

_STAGE_KEY = re.compile(r"^stages\.(\d{1,3})\.")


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


def _num_stages(keys: Mapping[str, torch.Tensor]) -> int:
    indices = {int(m.group(1)) for m in map(_STAGE_KEY.match, keys) if m}
    if any(k.startswith("stages.") and not _STAGE_KEY.match(k) for k in keys) or not indices:
        raise CheckpointError(f"state dict has malformed or no stage keys (at most {MAX_STAGES} stages)")
    num_stages = 1 + max(indices)
    if num_stages > MAX_STAGES or indices != set(range(num_stages)):
        raise CheckpointError(f"state dict names stages {sorted(indices)[:8]}; expected 0..N-1 with N <= {MAX_STAGES}")
    return num_stages


def _size(keys: Mapping[str, torch.Tensor], key: str, dim: int, limit: int, what: str) -> Union[int, None]:
    tensor = keys.get(key)
    if tensor is None:
        return None
    if tensor.dim() <= dim or not 1 <= tensor.shape[dim] <= limit:
        raise CheckpointError(f"`{key}` has shape {tuple(tensor.shape)}: not a plausible {what} (1..{limit})")
    return int(tensor.shape[dim])


def _hypotheses(keys: Mapping[str, torch.Tensor], num_stages: int, given: Any) -> tuple[int, ...]:
    defaults = [48, 32, 8][:num_stages] + [8] * max(0, num_stages - 3)
    revealed = {
        k: _size(keys, f"stages.{k}.rem.conv0.conv.weight", 1, MAX_HYPOTHESES, "hypothesis count")
        for k in range(num_stages - 1)
    }
    revealed = {k: d for k, d in revealed.items() if d is not None}
    if given is None:
        return tuple(revealed.get(k, d) for k, d in enumerate(defaults))
    given = tuple(given)
    if len(given) != num_stages:
        raise CheckpointError(
            f"`num_hypotheses`={given} has {len(given)} entries but the checkpoint has {num_stages} stages"
        )
    for k, d in revealed.items():
        if given[k] != d:
            raise CheckpointError(
                f"`num_hypotheses`={given} contradicts the checkpoint: REM {k} takes {d} input channels, "
                f"so D_{k + 1} = {d}"
            )
    return given


def official_config_for(state_dict: Mapping[str, torch.Tensor], kind: str, **overrides: Any) -> DDRNetConfig:
    """An official-compatible config whose stage count, widths and hypothesis counts match the weights.

    Args:
        state_dict: official or library key names.
        kind: ``"ddrnet"`` or ``"casmvsnet"``.
        **overrides: :class:`DDRNetConfig` fields to change. ``num_hypotheses`` must agree with what the
            REM weights reveal; the counts they do not reveal default to ``(48, 32, 8)`` (see the module).

    Raises:
        CheckpointError: implausible stage counts or shapes (more than :data:`MAX_STAGES` stages, widths
            above :data:`MAX_WIDTH`, ``D`` above :data:`MAX_HYPOTHESES`), or a contradicting override.
    """
    check_choice(kind, "kind", KINDS[1:])
    keys = official_to_library_keys(state_dict)
    n = _num_stages(keys)
    settings: dict[str, Any] = {}
    width = _size(keys, "feature.conv0.0.conv.weight", 0, MAX_WIDTH, "FPN width")
    if width is not None:
        settings["feature_channels"] = width
    widths = [
        _size(keys, f"stages.{k}.regularizer.conv0.conv.weight", 0, MAX_WIDTH, "3D U-Net width") for k in range(n)
    ]
    if all(w is not None for w in widths):
        settings["regularizer_channels"] = tuple(widths)
    settings["num_hypotheses"] = _hypotheses(keys, n, overrides.pop("num_hypotheses", None))
    if n != 3:
        settings["interval_ratios"] = tuple(float(2 ** (n - 1 - k)) for k in range(n))
        settings["depth_loss_weights"] = tuple(0.5 * 2**k for k in range(n))
        settings["groups"] = (8,) * n
        if kind == "ddrnet":
            settings["refined_loss_weights"] = ((3.0,) + (0.0,) * (n - 2))[: n - 1]
    settings.update(overrides)
    preset = DDRNetConfig.official_ddrnet() if kind == "ddrnet" else DDRNetConfig.official_casmvsnet()
    return preset.replace(**settings)


def _read(path_or_state_dict: Any, map_location: Any) -> tuple[dict[str, Any], str]:
    if isinstance(path_or_state_dict, Mapping):
        return state_dict_of(path_or_state_dict, "state dict"), "state dict"
    source = os.fspath(path_or_state_dict)
    return load_checkpoint_file(source, map_location), source


def load_official_checkpoint(
    path_or_state_dict: Union[str, os.PathLike, Mapping[str, torch.Tensor]],
    kind: str = "auto",
    map_location: Any = "cpu",
    *,
    grid_sample: str = "trained",
    **config_overrides: Any,
) -> DDRNet:
    """A :class:`DDRNet` configured to reproduce an official DDR-Net or CasMVSNet checkpoint.

    The state dict is checked against a skeleton of the model on the ``meta`` device (keys, shapes,
    dtype kinds, finite values) before the model is built or anything is copied.

    Args:
        path_or_state_dict: a checkpoint file (``{'epoch', 'model', 'optimizer'}``), or a state dict.
        kind: ``"auto"`` (REM weights present → DDR-Net), ``"ddrnet"`` or ``"casmvsnet"``. A CasMVSNet
            checkpoint gives a DDRNet with the fixed sampler, which is CasMVSNet.
        map_location: passed to :func:`torch.load`.
        grid_sample: ``"trained"`` (default): the ``align_corners=True`` warp of torch < 1.3, which the
            released weights were trained and evaluated with (it reproduces the golden vectors);
            ``"torch>=1.3"``: the half-pixel warp (``align_corners=False``) that the official scripts
            give when run on torch >= 1.3.
        **config_overrides: :class:`DDRNetConfig` fields to change. ``num_hypotheses`` is needed for
            CasMVSNet checkpoints not trained with ``(48, 32, 8)`` (their weights do not reveal ``D``).

    Returns:
        The model in eval mode.

    Raises:
        FileNotFoundError: the file does not exist.
        CheckpointError: not a checkpoint, implausible shapes, or its keys/shapes do not match (the first
            ones are named).

    Example:
        >>> sd = DDRNet(DDRNetConfig.official_ddrnet()).official_state_dict()
        >>> load_official_checkpoint(sd).config.sampler
        'learned'
        >>> load_official_checkpoint(sd, grid_sample="torch>=1.3").config.align_corners
        False
    """
    check_choice(kind, "kind", KINDS)
    check_choice(grid_sample, "grid_sample", tuple(GRID_SAMPLE))
    align = config_overrides.setdefault("align_corners", GRID_SAMPLE[grid_sample])
    if align != GRID_SAMPLE[grid_sample]:
        raise ValueError(f"`align_corners={align}` contradicts `grid_sample={grid_sample!r}`; pass one of them")
    state_dict, source = _read(path_or_state_dict, map_location)
    kind = detect_kind(state_dict) if kind == "auto" else kind
    config = official_config_for(state_dict, kind, **config_overrides)
    given = official_to_library_keys(state_dict)
    with torch.device("meta"):
        skeleton = DDRNet(config)
    check_state_dict(skeleton.state_dict(), given, source)
    model = DDRNet(config)
    model.load_state_dict(given, strict=True)
    return model.eval()
