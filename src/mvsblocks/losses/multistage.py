"""The multi-stage depth loss (paper Eq. 8), a drop-in for CasMVSNet's ``cas_mvsnet_loss``.

``Loss = Σ_k α_k L_k + Σ_k β_k L_k^refined`` with smooth-L1 ``L_k`` on each stage's depth and
``L_k^refined`` on its clamp-refined depth.

Stage outputs are read as mappings (``outputs["stage1"]["depth"]``), so CasMVSNet dicts, DDR-Net dicts
and :class:`mvsblocks.models.DDRNetOutput` all work. Keys read from each stage:

- ``"depth"`` ``(B, H, W)``: required.
- ``"refined_depth"`` ``(B, H, W)``: used as is when present; otherwise it is computed with
  :func:`clamp_refined_depth` from ``"probability"`` (or ``"prob_volume"``), ``"hypotheses"`` (or
  ``"depth_values"``) and the next range ``"lo"``/``"hi"`` at the stage's resolution. A stage without
  these contributes no refined term (so plain CasMVSNet outputs give the CasMVSNet loss).
  :class:`mvsblocks.models.StageOutput` is never recomputed: the model sets ``refined_depth`` exactly
  for the stages its config gives a refined weight (none for the CasMVSNet configuration).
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

__all__ = ["MultiStageDepthLoss", "cas_mvsnet_loss", "ddr_loss", "stage_keys"]


def stage_keys(outputs: Mapping[str, Any]) -> list[str]:
    """The ``"stageN"`` keys of ``outputs``, ordered by ``N``."""
    keys = [k for k in outputs if k.startswith("stage") and k[5:].isdigit()]
    if not keys:
        raise ValueError(f"`outputs` must hold per-stage entries 'stage1', 'stage2', ...; got keys {list(outputs)}")
    return sorted(keys, key=lambda k: int(k[5:]))


def _first(stage: Mapping[str, Any], *names: str) -> Optional[torch.Tensor]:
    for name in names:
        value = stage.get(name) if hasattr(stage, "get") else None
        if value is not None:
            return value
    return None


def _refined(stage: Mapping[str, Any], eps: float, soft_temperature: Optional[float]) -> Optional[torch.Tensor]:
    refined = _first(stage, "refined_depth")
    if refined is not None or getattr(type(stage), "refined_is_explicit", False):
        return refined
    probability = _first(stage, "probability", "prob_volume")
    hypotheses = _first(stage, "hypotheses", "depth_values")
    lo, hi = _first(stage, "lo"), _first(stage, "hi")
    if probability is None or hypotheses is None or lo is None or hi is None:
        return None
    return clamp_refined_depth(probability, hypotheses, lo, hi, eps, soft_temperature)


def _weight(weights: Optional[Sequence[float]], index: int, default: float) -> float:
    if weights is None:
        return default
    return float(weights[index]) if index < len(weights) else 0.0


def _check_lengths(
    num_stages: int, dlossw: Optional[Sequence[float]], refined_weights: Sequence[float], refine_list: Any
) -> None:
    """α needs one entry per stage; β and the official ``refine_depth_map`` may be shorter, never longer."""
    if dlossw is not None and len(dlossw) != num_stages:
        raise ValueError(f"`dlossw` must have one weight per stage ({num_stages}), got {len(dlossw)}: {dlossw}")
    if len(refined_weights) > num_stages:
        raise ValueError(
            f"`refined_weights` may have at most one weight per stage ({num_stages}), got {len(refined_weights)}: "
            f"{refined_weights}"
        )
    if refine_list is not None and len(refine_list) > num_stages:
        raise ValueError(
            f"`refine_depth_map` may hold at most one refined depth per stage ({num_stages}), got {len(refine_list)}"
        )


def _stage_targets(key: str, depth_gt_ms: Mapping[str, Any], mask_ms: Mapping[str, Any]):
    for name, ms in (("depth_gt_ms", depth_gt_ms), ("mask_ms", mask_ms)):
        if key not in ms:
            raise KeyError(f"`{name}` has no entry {key!r} for the output stage {key!r}; it has {sorted(ms)}")
    return depth_gt_ms[key], mask_ms[key]


class MultiStageDepthLoss(nn.Module):
    """``Σ α_k smoothL1(depth_k) + Σ β_k smoothL1(refined_k)`` over the masked pixels of every stage.

    Args:
        dlossw: ``α`` per stage (default ``(0.5, 1.0, 2.0)``); ``None`` weighs every stage 1. Its length
            must be the number of stages in the outputs.
        refined_weights: ``β`` per stage (default ``(3.0, 0.0)``; missing entries count as 0, more entries
            than stages are an error; ``None`` means no refined terms). A zero weight still keeps the term
            in the graph, so DistributedDataParallel sees every parameter.
        eps: see :func:`clamp_refined_depth`.
        soft_temperature: soft clamp window for the refined depth (``None``: official hard clamp).
        beta: smooth-L1 threshold.

    Every weight, ``eps`` and ``beta`` must be finite and ``>= 0``, ``soft_temperature`` ``None`` or ``> 0``
    (checked here and, for a ``dlossw`` passed to the call, at the call). The total is a scalar of the
    stage losses' promoted dtype, at least float32 (see :func:`masked_smooth_l1`).

    Call forms (both return ``(total, last_stage_loss)``):
        - ``loss(outputs, depth_gt_ms, mask_ms, dlossw=None)``: CasMVSNet's ``cas_mvsnet_loss``;
        - ``loss(outputs, refine_depth_map, depth_gt_ms, mask_ms, dlossw=None)``: DDR-Net's ``ddr_loss``,
          where ``refine_depth_map`` is a list of refined depths for the first stages.

    Both also take ``scale_ms``: per-stage ``(B, H, W)`` units of the depth error (e.g. the depth change of
    one pixel of reprojection at the stage's resolution, :func:`mvsblocks.metrics.tolerance_ms`), so that
    every term, the refined ones too, is the smooth-L1 of ``error / scale`` (``beta`` in that unit); a pixel
    whose scale is not finite and ``> 0`` counts as masked. ``None`` (the default) keeps depth units.

    Example:
        >>> gt = {f"stage{i}": torch.full((1, 4, 4), 2.0) for i in (1, 2, 3)}
        >>> mask = {k: torch.ones(1, 4, 4) for k in gt}
        >>> outputs = {k: {"depth": v + 1.0} for k, v in gt.items()}
        >>> total, last = MultiStageDepthLoss()(outputs, gt, mask)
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

    def forward(self, outputs: Mapping[str, Any], *args: Any, **kwargs: Any) -> tuple[torch.Tensor, torch.Tensor]:
        refine_list, depth_gt_ms, mask_ms, scale_ms = _parse_call(args, kwargs)
        dlossw = check_weights(kwargs["dlossw"], "dlossw") if "dlossw" in kwargs else self.dlossw
        keys = stage_keys(outputs)
        _check_lengths(len(keys), dlossw, self.refined_weights, refine_list)
        total: Optional[torch.Tensor] = None
        depth_loss: Optional[torch.Tensor] = None
        for index, key in enumerate(keys):
            stage = outputs[key]
            gt, mask = _stage_targets(key, depth_gt_ms, mask_ms)
            scale = None if scale_ms is None else _stage_scale(key, scale_ms)
            depth_loss = masked_smooth_l1(stage["depth"], gt, mask, self.beta, scale)
            term = _weight(dlossw, index, 1.0) * depth_loss
            refined = refine_list[index] if refine_list is not None and index < len(refine_list) else None
            if refine_list is None:
                refined = _refined(stage, self.eps, self.soft_temperature)
            if refined is not None:
                refined_loss = masked_smooth_l1(refined, gt, mask, self.beta, scale)
                term = term + _weight(self.refined_weights, index, 0.0) * refined_loss
            total = term if total is None else total + term
        assert total is not None and depth_loss is not None
        return total, depth_loss

    def extra_repr(self) -> str:
        return f"dlossw={self.dlossw}, refined_weights={self.refined_weights}, soft_temperature={self.soft_temperature}"


def _stage_scale(key: str, scale_ms: Mapping[str, Any]) -> torch.Tensor:
    if key not in scale_ms:
        raise KeyError(f"`scale_ms` has no entry {key!r} for the output stage {key!r}; it has {sorted(scale_ms)}")
    return scale_ms[key]


def _parse_call(args: Sequence[Any], kwargs: dict[str, Any]):
    """Split ``(depth_gt_ms, mask_ms)`` or ``(refine_depth_map, depth_gt_ms, mask_ms)``, and ``scale_ms``."""
    args = list(args)
    refine = kwargs.pop("refine_depth_map", None)
    if args and isinstance(args[0], (list, tuple)):
        refine = args.pop(0)
    depth_gt_ms = args.pop(0) if args else kwargs.pop("depth_gt_ms", None)
    mask_ms = args.pop(0) if args else kwargs.pop("mask_ms", None)
    if not isinstance(depth_gt_ms, Mapping) or not isinstance(mask_ms, Mapping):
        raise TypeError(
            "expected loss(outputs, depth_gt_ms, mask_ms) or loss(outputs, refine_depth_map, depth_gt_ms, "
            "mask_ms), with per-stage dicts {'stage1': (B, H, W), ...}"
        )
    scale_ms = kwargs.pop("scale_ms", None)
    if scale_ms is not None and not isinstance(scale_ms, Mapping):
        raise TypeError(
            f"`scale_ms` must be None or a per-stage dict {{'stage1': (B, H, W), ...}}, got {type(scale_ms)}"
        )
    unknown = set(kwargs) - {"dlossw"}
    if unknown or args:
        raise TypeError(f"unexpected arguments: {sorted(unknown) or args}")
    return refine, depth_gt_ms, mask_ms, scale_ms


def cas_mvsnet_loss(inputs: Mapping[str, Any], *args: Any, **kwargs: Any) -> tuple[torch.Tensor, torch.Tensor]:
    """Drop-in for CasMVSNet's ``cas_mvsnet_loss(inputs, depth_gt_ms, mask_ms, dlossw=...)``.

    Also takes DDR-Net's official form ``(inputs, refine_depth_map, depth_gt_ms, mask_ms, dlossw=...)``.
    Plain CasMVSNet outputs give exactly the CasMVSNet loss; DDR-Net outputs that carry the keys listed
    in this module's docstring also get the refined terms with ``β = refined_weights`` (default (3, 0)).
    Without ``dlossw`` every stage weighs 1, as in CasMVSNet's function; :class:`MultiStageDepthLoss`
    instead defaults to the paper's ``α = (0.5, 1, 2)`` (CasMVSNet's training scripts pass that too).

    Example:
        >>> gt = {f"stage{i}": torch.full((1, 2, 2), 2.0) for i in (1, 2, 3)}
        >>> mask = {k: torch.ones(1, 2, 2) for k in gt}
        >>> total, last = cas_mvsnet_loss({k: {"depth": v + 1.0} for k, v in gt.items()}, gt, mask, dlossw=[1, 1, 1])
        >>> round(total.item(), 3)
        1.5
    """
    refined_weights = kwargs.pop("refined_weights", (3.0, 0.0))
    loss = MultiStageDepthLoss(dlossw=None, refined_weights=refined_weights)
    return loss(inputs, *args, **kwargs)


def ddr_loss(inputs: Mapping[str, Any], *args: Any, **kwargs: Any) -> tuple[torch.Tensor, torch.Tensor]:
    """Deprecated alias of :func:`cas_mvsnet_loss`, which takes both call forms."""
    warnings.warn(
        "ddr_loss is deprecated; cas_mvsnet_loss takes both the CasMVSNet and the DDR-Net call forms",
        DeprecationWarning,
        stacklevel=2,
    )
    return cas_mvsnet_loss(inputs, *args, **kwargs)
