"""Typed model outputs that also read as the CasMVSNet / DDR-Net output dicts.

``out["stage1"]["depth"]``, ``out["depth"]`` (the last stage's), ``out.stages[0].depth`` and the
official key names (``"prob_volume"``, ``"depth_values"``, ``"uncertaintyMap"``) all work.

Optional fields (``uncertainty``, ``lo``, ``hi``, ``refined_depth``) that a stage does not produce read
as ``None`` whichever way they are read, like the official outputs: ``out["stage3"]["uncertainty"]``,
``out.stages[-1].uncertainty`` and ``.get("uncertainty")`` are all ``None`` (``.get(key, default)`` gives
``default``). ``key in stage``, ``keys()``, ``items()`` and iteration list only the fields that hold a
tensor, so iterating never yields ``None``. Unknown names raise :class:`KeyError`.

Example:
    >>> t = torch.zeros(1, 2, 2)
    >>> stage = StageOutput(t, t, t[:, None], t[:, None])
    >>> stage["uncertainty"] is None, stage.get("uncertaintyMap", "n/a"), "uncertainty" in stage
    (True, 'n/a', False)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar, Optional

import torch

__all__ = ["DDRNetOutput", "StageOutput"]

_ALIASES = {
    "prob_volume": "probability",
    "depth_values": "hypotheses",
    "uncertaintyMap": "uncertainty",
    "confidence": "photometric_confidence",
}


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
        return isinstance(key, str) and self.get(key) is not None

    def items(self) -> list[tuple[str, Any]]:
        return [(k, self[k]) for k in self.keys()]

    def __iter__(self) -> Iterator[str]:
        return iter(self.keys())


@dataclass(frozen=True)
class StageOutput(_ReadsLikeADict):
    """One stage's outputs, all at the stage's resolution.

    Attributes:
        depth: ``(B, H, W)`` soft-argmin depth.
        photometric_confidence: ``(B, H, W)``.
        probability: ``(B, D, H, W)``.
        hypotheses: ``(B, D, H, W)``.
        uncertainty: ``(B, H, W)`` REM output ``C``, or ``None`` without REM.
        lo: ``(B, H, W)`` lower bound of the next stage's range at this resolution (``None`` at the last).
        hi: ``(B, H, W)`` upper bound of the next range.
        refined_depth: ``(B, H, W)`` clamp-refined depth (Eqs. 5-7), or ``None`` at the last stage.
    """

    depth: torch.Tensor
    photometric_confidence: torch.Tensor
    probability: torch.Tensor
    hypotheses: torch.Tensor
    uncertainty: Optional[torch.Tensor] = None
    lo: Optional[torch.Tensor] = None
    hi: Optional[torch.Tensor] = None
    refined_depth: Optional[torch.Tensor] = None

    #: the model decided whether this stage has a refined depth; losses must not recompute it from lo/hi
    refined_is_explicit: ClassVar[bool] = True

    def __getitem__(self, key: str) -> Optional[torch.Tensor]:
        """The field ``key`` (official aliases accepted); ``None`` for an optional field not produced."""
        name = _ALIASES.get(key, key) if isinstance(key, str) else key
        if name not in self._field_names():
            raise KeyError(key)
        return getattr(self, name)

    def keys(self) -> list[str]:
        return [name for name in self._field_names() if getattr(self, name) is not None]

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

    @property
    def refine_depth_map(self) -> list[torch.Tensor]:
        """The refined depths of the stages that have one (the official second return value)."""
        return [s.refined_depth for s in self.stages if s.refined_depth is not None]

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

    def __len__(self) -> int:
        return len(self.keys())
