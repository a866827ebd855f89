"""Typed model outputs that also read as the CasMVSNet / DDR-Net output dicts.

``out["stage1"]["depth"]``, ``out["depth"]`` (the last stage's), ``out.stages[0].depth`` and the
official key names (``"prob_volume"``, ``"depth_values"``, ``"uncertaintyMap"``) all work.

Each stage's output is its own: what it regressed and the range it sampled (``range_lo``/``range_hi``,
expressed at the previous stage's resolution, which is what the previous stage's clamp-refined depth
needs; :func:`mvsblocks.losses.refined_depths` computes those from the outputs).

``keys()`` lists every field that can be read, the same for every stage: optional fields that a stage
does not produce (``uncertainty`` without REM, ``range_lo``/``range_hi`` at the first stage) are listed
and read as ``None``, like the official outputs; ``.get(key, default)`` gives ``default`` for them.
``key in stage`` holds for every field and official alias. Unknown names raise :class:`KeyError`.

Example:
    >>> t = torch.zeros(1, 2, 2)
    >>> stage = StageOutput(t, t, t[:, None], t[:, None])
    >>> stage["uncertainty"] is None, stage.get("uncertaintyMap", "n/a"), "uncertainty" in stage.keys()
    (True, 'n/a', True)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Optional

import torch

__all__ = ["OFFICIAL_KEYS", "DDRNetOutput", "StageOutput"]

#: the official outputs' names of the fields that the library names otherwise, ``{field: official key}``
OFFICIAL_KEYS = {"probability": "prob_volume", "hypotheses": "depth_values", "uncertainty": "uncertaintyMap"}
#: every name a stage also reads under: the official keys and ``confidence``
_ALIASES = {official: name for name, official in OFFICIAL_KEYS.items()} | {"confidence": "photometric_confidence"}


class _ReadsLikeADict:
    """``get``, ``in``, ``items`` and iteration on top of ``__getitem__`` and ``keys``."""

    def __getitem__(self, key: str) -> Any:  # pragma: no cover - defined by the subclasses
        raise NotImplementedError

    def keys(self) -> list[str]:  # pragma: no cover - defined by the subclasses
        raise NotImplementedError

    def get(self, key: str, default: Any = None) -> Any:
        """The value of ``key``, or ``default`` when the key is unknown or the field is ``None``."""
        try:
            value = self[key]
        except KeyError:
            return default
        return default if value is None else value

    def __contains__(self, key: object) -> bool:
        try:
            self[key]  # type: ignore[index]
        except KeyError:
            return False
        return True

    def items(self) -> list[tuple[str, Any]]:
        return [(k, self[k]) for k in self.keys()]

    def values(self) -> list[Any]:
        return [self[k] for k in self.keys()]

    def __iter__(self) -> Iterator[str]:
        return iter(self.keys())

    def __len__(self) -> int:
        return len(self.keys())


@dataclass(frozen=True)
class StageOutput(_ReadsLikeADict):
    """One stage's outputs, all at the stage's resolution.

    Attributes:
        depth: ``(B, H, W)`` soft-argmin depth.
        photometric_confidence: ``(B, H, W)``.
        probability: ``(B, D, H, W)``.
        hypotheses: ``(B, D, H, W)``.
        uncertainty: ``(B, H, W)`` REM output ``C``, or ``None`` without REM.
        range_lo: ``(B, h, w)`` lower bound of the range this stage sampled, at the previous stage's
            resolution ``h × w`` (``None`` at the first stage).
        range_hi: ``(B, h, w)`` its upper bound.
    """

    depth: torch.Tensor
    photometric_confidence: torch.Tensor
    probability: torch.Tensor
    hypotheses: torch.Tensor
    uncertainty: Optional[torch.Tensor] = None
    range_lo: Optional[torch.Tensor] = None
    range_hi: Optional[torch.Tensor] = None

    def __getitem__(self, key: str) -> Optional[torch.Tensor]:
        """The field ``key`` (official aliases accepted); ``None`` for an optional field not produced."""
        name = _ALIASES.get(key, key) if isinstance(key, str) else key
        if name not in self._field_names():
            raise KeyError(key)
        return getattr(self, name)

    def keys(self) -> list[str]:
        """Every field name (those a stage does not produce read as ``None``)."""
        return list(self._field_names())

    def replace(self, **changes: Any) -> StageOutput:
        return dataclasses.replace(self, **changes)

    @staticmethod
    def _field_names() -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(StageOutput))


@dataclass(frozen=True)
class DDRNetOutput(_ReadsLikeADict):
    """All stages' outputs, coarse to fine.

    Reads as the CasMVSNet dict: keys ``"stage1"`` ... ``"stageN"`` give :class:`StageOutput`, and the
    last stage's fields are available at the top level (``out["depth"]``).

    Attributes:
        stages: tuple of :class:`StageOutput`, stage 1 first.
    """

    stages: tuple[StageOutput, ...]

    @property
    def depth(self) -> torch.Tensor:
        """The final depth ``(B, H, W)``."""
        return self.stages[-1].depth

    @property
    def confidence(self) -> torch.Tensor:
        """The final photometric confidence ``(B, H, W)``."""
        return self.stages[-1].photometric_confidence

    def __getitem__(self, key: str) -> Any:
        if not isinstance(key, str):
            raise KeyError(key)
        if key.startswith("stage") and key[5:].isdigit():
            index = int(key[5:]) - 1
            if not 0 <= index < len(self.stages):
                raise KeyError(key)
            return self.stages[index]
        return self.stages[-1][key]

    def keys(self) -> list[str]:
        return [f"stage{i + 1}" for i in range(len(self.stages))] + self.stages[-1].keys()
