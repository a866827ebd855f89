"""The multi-stage depth loss (paper Eq. 8), a drop-in for CasMVSNet's ``cas_mvsnet_loss``.

``Loss = Σ_k α_k L_k + Σ_k β_k L_k^refined`` with smooth-L1 ``L_k`` on each stage's depth and
``L_k^refined`` on its clamp-refined depth.

Stage outputs are read as mappings (``outputs["stage1"]["depth"]``), so CasMVSNet dicts, DDR-Net dicts
and :class:`mvsblocks.models.DDRNetOutput` all work. Keys read from each stage:

- ``"depth"`` ``(B, H, W)``: required.
- the refined depth of stage ``k`` (:func:`refined_depths`) is computed from stage ``k``'s
  ``"probability"`` (or ``"prob_volume"``) and ``"hypotheses"`` (or ``"depth_values"``) and the range
  that stage ``k + 1`` sampled, which stage ``k + 1`` carries as ``"range_lo"``/``"range_hi"`` at stage
  ``k``'s resolution (as :class:`mvsblocks.models.DDRNet`'s outputs do). A stage dict that holds a
  ``"refined_depth"`` (e.g. computed by the official code) gives it as is. A stage without either has no
  refined term, so plain CasMVSNet outputs give the CasMVSNet loss.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any, Optional

import torch
from torch import nn

from mvsblocks.losses.clamp_refined import clamp_refined_depth
from mvsblocks.losses.masked import masked_smooth_l1
from mvsblocks.losses.numerics import check_nonnegative, check_weights

__all__ = ["MultiStageDepthLoss", "cas_mvsnet_loss", "refined_depths"]


def _stage_keys(outputs: Mapping[str, Any]) -> list[str]:
    """The ``"stageN"`` keys of ``outputs``, ordered by ``N``."""
    if not isinstance(outputs, Mapping) and not (hasattr(outputs, "keys") and hasattr(outputs, "__getitem__")):
        raise TypeError(f"`outputs` must be a mapping {{'stage1': {{...}}, ...}}, got {type(outputs).__name__}")
    keys = [k for k in outputs.keys() if isinstance(k, str) and k.startswith("stage") and k[5:].isdigit()]  # noqa: SIM118 (outputs may be a mapping-like)
    if not keys:
        raise ValueError(
            f"`outputs` must hold per-stage entries 'stage1', 'stage2', ...; got keys {list(outputs.keys())}"
        )
    return sorted(keys, key=lambda k: int(k[5:]))


def _first(stage: Any, *names: str) -> Optional[torch.Tensor]:
    for name in names:
        value = stage.get(name) if hasattr(stage, "get") else None
        if value is not None:
            return value
    return None


def _refined(stage: Any, following: Any, eps: float, soft_temperature: Optional[float]) -> Optional[torch.Tensor]:
    given = _first(stage, "refined_depth")
    if given is not None:
        return given
    if following is None:
        return None
    lo, hi = _first(following, "range_lo"), _first(following, "range_hi")
    probability = _first(stage, "probability", "prob_volume")
    hypotheses = _first(stage, "hypotheses", "depth_values")
    if probability is None or hypotheses is None or lo is None or hi is None:
        return None
    return clamp_refined_depth(probability, hypotheses, lo, hi, eps, soft_temperature)


def refined_depths(
    outputs: Mapping[str, Any], eps: float = 1e-10, soft_temperature: Optional[float] = None
) -> list[Optional[torch.Tensor]]:
    """The clamp-refined depth (paper Eqs. 5-7) of every stage, computed from the stage outputs.

    Stage ``k``'s refined depth clamps its probability volume to the range stage ``k + 1`` sampled
    (``outputs["stage{k+2}"]["range_lo"]``/``["range_hi"]``, at stage ``k``'s resolution); a stage dict that
    holds a ``"refined_depth"`` gives it as is.

    Args:
        outputs: per-stage mappings ``{"stage1": {...}, ...}`` (e.g. :class:`mvsblocks.models.DDRNetOutput`).
        eps, soft_temperature: see :func:`clamp_refined_depth`.

    Returns:
        One entry per stage, coarse first: ``(B, H_k, W_k)``, or ``None`` for a stage without one (always the
        last, whose range no stage refines).

    Example:
        >>> p = torch.softmax(torch.randn(1, 8, 2, 2), 1)
        >>> L = torch.linspace(1, 8, 8).view(1, 8, 1, 1).expand(1, 8, 2, 2)
        >>> lo, hi = torch.full((1, 2, 2), 2.0), torch.full((1, 2, 2), 5.0)
        >>> out = {"stage1": {"depth": (p * L).sum(1), "probability": p, "hypotheses": L},
        ...        "stage2": {"depth": torch.zeros(1, 4, 4), "range_lo": lo, "range_hi": hi}}
        >>> [None if r is None else tuple(r.shape) for r in refined_depths(out)]
        [(1, 2, 2), None]
    """
    eps = check_nonnegative(eps, "eps")
    soft_temperature = check_nonnegative(soft_temperature, "soft_temperature", positive=True, optional=True)
    stages = [outputs[k] for k in _stage_keys(outputs)]
    return [
        _refined(stage, stages[i + 1] if i + 1 < len(stages) else None, eps, soft_temperature)
        for i, stage in enumerate(stages)
    ]


def _weight(weights: Optional[Sequence[float]], index: int, default: float) -> float:
    if weights is None:
        return default
    return float(weights[index]) if index < len(weights) else 0.0


def _check_lengths(num_stages: int, dlossw: Optional[Sequence[float]], refined_weights: Sequence[float]) -> None:
    """α needs one entry per stage; β may be shorter, never longer."""
    if dlossw is not None and len(dlossw) != num_stages:
        raise ValueError(f"`dlossw` must have one weight per stage ({num_stages}), got {len(dlossw)}: {dlossw}")
    if len(refined_weights) > num_stages:
        raise ValueError(
            f"`refined_weights` may have at most one weight per stage ({num_stages}), got {len(refined_weights)}: "
            f"{refined_weights}"
        )


def _stage_targets(key: str, depth_gt_ms: Mapping[str, Any], mask_ms: Mapping[str, Any]):
    for name, ms in (("depth_gt_ms", depth_gt_ms), ("mask_ms", mask_ms)):
        if key not in ms:
            raise KeyError(f"`{name}` has no entry {key!r} for the output stage {key!r}; it has {sorted(ms)}")
    return depth_gt_ms[key], mask_ms[key]


def _check_targets(depth_gt_ms: Any, mask_ms: Any, scale_ms: Any) -> None:
    if not isinstance(depth_gt_ms, Mapping) or not isinstance(mask_ms, Mapping):
        raise TypeError(
            "expected loss(outputs, depth_gt_ms, mask_ms, dlossw=...) with per-stage dicts {'stage1': (B, H, W), ...}, "
            f"got depth_gt_ms={type(depth_gt_ms).__name__}, mask_ms={type(mask_ms).__name__}"
        )
    if scale_ms is not None and not isinstance(scale_ms, Mapping):
        raise TypeError(
            f"`scale_ms` must be None or a per-stage dict {{'stage1': (B, H, W), ...}}, got {type(scale_ms)}"
        )


_UNSET: Any = object()


class MultiStageDepthLoss(nn.Module):
    """``Σ α_k smoothL1(depth_k) + Σ β_k smoothL1(refined_k)`` over the masked pixels of every stage.

    Args:
        dlossw: ``α`` per stage (default ``(0.5, 1.0, 2.0)``); ``None`` weighs every stage 1. Its length
            must be the number of stages in the outputs.
        refined_weights: ``β`` per stage (default ``(3.0, 0.0)``; missing entries count as 0, more entries
            than stages are an error; ``None`` or ``()`` means no refined terms). A zero weight still keeps
            the term in the graph, so DistributedDataParallel sees every parameter. A stage whose ``β`` is
            ``> 0`` but whose refined depth cannot be formed (no range carried by the next stage) adds no
            refined term and is warned about once per loss.
        eps: see :func:`clamp_refined_depth`.
        soft_temperature: soft clamp window for the refined depth (``None``: official hard clamp).
        beta: smooth-L1 threshold.

    Every weight, ``eps`` and ``beta`` must be finite and ``>= 0``, ``soft_temperature`` ``None`` or ``> 0``
    (checked here and, for a ``dlossw`` passed to the call, at the call). The total is a scalar of the
    stage losses' promoted dtype, at least float32 (see :func:`masked_smooth_l1`).

    Call: ``loss(outputs, depth_gt_ms, mask_ms, dlossw=None, scale_ms=None)`` → ``(total, last_stage_loss)``,
    CasMVSNet's ``cas_mvsnet_loss`` form; a ``dlossw`` given to the call replaces the constructor's.
    ``scale_ms``: per-stage ``(B, H, W)`` units of the depth error (e.g. the depth change of one pixel of
    reprojection at the stage's resolution, :func:`mvsblocks.metrics.tolerance_ms`), so that every term,
    the refined ones too, is the smooth-L1 of ``error / scale`` (``beta`` in that unit); a pixel whose
    scale is not finite and ``> 0`` counts as masked. ``None`` (the default) keeps depth units.

    Example:
        >>> gt = {f"stage{i}": torch.full((1, 4, 4), 2.0) for i in (1, 2, 3)}
        >>> mask = {k: torch.ones(1, 4, 4) for k in gt}
        >>> outputs = {k: {"depth": v + 1.0} for k, v in gt.items()}
        >>> total, last = MultiStageDepthLoss(refined_weights=())(outputs, gt, mask)
        >>> round(total.item(), 3), round(last.item(), 3)  # (0.5 + 1 + 2) * 0.5
        (1.75, 0.5)
    """

    def __init__(
        self,
        dlossw: Optional[Sequence[float]] = (0.5, 1.0, 2.0),
        refined_weights: Optional[Sequence[float]] = (3.0, 0.0),
        eps: float = 1e-10,
        soft_temperature: Optional[float] = None,
        beta: float = 1.0,
    ) -> None:
        super().__init__()
        self.dlossw = check_weights(dlossw, "dlossw")
        self.refined_weights = check_weights(refined_weights, "refined_weights") or ()
        self.eps = check_nonnegative(eps, "eps")
        self.soft_temperature = check_nonnegative(soft_temperature, "soft_temperature", positive=True, optional=True)
        self.beta = check_nonnegative(beta, "beta")
        self._warned = False

    def forward(
        self,
        outputs: Mapping[str, Any],
        depth_gt_ms: Mapping[str, torch.Tensor],
        mask_ms: Mapping[str, torch.Tensor],
        dlossw: Optional[Sequence[float]] = _UNSET,
        scale_ms: Optional[Mapping[str, torch.Tensor]] = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        _check_targets(depth_gt_ms, mask_ms, scale_ms)
        dlossw = self.dlossw if dlossw is _UNSET else check_weights(dlossw, "dlossw")
        keys = _stage_keys(outputs)
        _check_lengths(len(keys), dlossw, self.refined_weights)
        stages = [outputs[key] for key in keys]
        total: Optional[torch.Tensor] = None
        depth_loss: Optional[torch.Tensor] = None
        missing: list[str] = []
        for index, (key, stage) in enumerate(zip(keys, stages)):
            gt, mask = _stage_targets(key, depth_gt_ms, mask_ms)
            scale = None if scale_ms is None else _stage_scale(key, scale_ms)
            depth_loss = masked_smooth_l1(stage["depth"], gt, mask, self.beta, scale)
            term = _weight(dlossw, index, 1.0) * depth_loss
            if index < len(self.refined_weights):
                following = stages[index + 1] if index + 1 < len(stages) else None
                refined = _refined(stage, following, self.eps, self.soft_temperature)
                if refined is not None:
                    refined_loss = masked_smooth_l1(refined, gt, mask, self.beta, scale)
                    term = term + self.refined_weights[index] * refined_loss
                elif self.refined_weights[index] > 0:
                    missing.append(key)
            total = term if total is None else total + term
        if missing and not self._warned:
            self._warned = True
            warnings.warn(
                f"MultiStageDepthLoss: {missing} have a refined weight (refined_weights={self.refined_weights}) "
                "but no range to refine with (the next stage carries no 'range_lo'/'range_hi' and the stage no "
                "'refined_depth'): their refined terms are left out; pass refined_weights=() for outputs without "
                "ranges",
                stacklevel=4,  # the caller of the module (past torch's __call__)
            )
        assert total is not None and depth_loss is not None
        return total, depth_loss

    def extra_repr(self) -> str:
        return f"dlossw={self.dlossw}, refined_weights={self.refined_weights}, soft_temperature={self.soft_temperature}"


def _stage_scale(key: str, scale_ms: Mapping[str, Any]) -> torch.Tensor:
    if key not in scale_ms:
        raise KeyError(f"`scale_ms` has no entry {key!r} for the output stage {key!r}; it has {sorted(scale_ms)}")
    return scale_ms[key]


def cas_mvsnet_loss(
    inputs: Mapping[str, Any],
    depth_gt_ms: Mapping[str, torch.Tensor],
    mask_ms: Mapping[str, torch.Tensor],
    dlossw: Optional[Sequence[float]] = None,
    *,
    refined_weights: Optional[Sequence[float]] = _UNSET,
    scale_ms: Optional[Mapping[str, torch.Tensor]] = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Drop-in for CasMVSNet's ``cas_mvsnet_loss(inputs, depth_gt_ms, mask_ms, dlossw=...)``.

    Plain CasMVSNet outputs give exactly the CasMVSNet loss; DDR-Net outputs whose stages carry their
    ranges (:class:`mvsblocks.models.DDRNetOutput`) also get the refined terms with
    ``β = refined_weights`` (default (3, 0)). With the default ``β``, outputs that carry no range at all
    get no refined term and no warning (the CasMVSNet case); a ``β`` given explicitly warns like
    :class:`MultiStageDepthLoss` for the stages it weighs that have no range. Without ``dlossw``
    every stage weighs 1, as in CasMVSNet's function; :class:`MultiStageDepthLoss` instead defaults to the
    paper's ``α = (0.5, 1, 2)`` (CasMVSNet's training scripts pass that too).

    Example:
        >>> gt = {f"stage{i}": torch.full((1, 2, 2), 2.0) for i in (1, 2, 3)}
        >>> mask = {k: torch.ones(1, 2, 2) for k in gt}
        >>> total, last = cas_mvsnet_loss({k: {"depth": v + 1.0} for k, v in gt.items()}, gt, mask, dlossw=[1, 1, 1])
        >>> round(total.item(), 3)
        1.5
    """
    given = refined_weights is not _UNSET
    loss = MultiStageDepthLoss(dlossw=None, refined_weights=refined_weights if given else (3.0, 0.0))
    if not given and not any(_first(inputs[k], "range_lo", "refined_depth") is not None for k in _stage_keys(inputs)):
        loss._warned = True  # CasMVSNet outputs: no range anywhere, so the CasMVSNet loss without a warning
    return loss(inputs, depth_gt_ms, mask_ms, dlossw, scale_ms)
