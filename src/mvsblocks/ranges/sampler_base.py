"""The interface every depth-range sampler implements, and the base of the ranges around the previous depth.

A sampler turns the previous stage into this stage's per-pixel hypotheses. Its per-stage constants (the
hypothesis count ``D_k``, the interval ratio ``r_k``, whether to clamp to the scene) are given to its
constructor; a call takes only what changes per forward: the previous stage, the scene range and the
output size.

- :meth:`DepthRangeSampler.forward` ``(prev, scene, size)`` → :class:`RangeSample` at ``size``;
- :meth:`DepthRangeSampler.bounds` ``(prev, scene)`` → the same range ``(lo, hi)`` at the previous
  stage's resolution (what the clamp-refined loss of the previous stage needs).

:class:`RelativeRange` is the base of the ranges ``[d - below, d + above]`` around the previous depth
``d``: subclasses define only :meth:`RelativeRange.half_widths`. The range is formed at the requested
size (maps upsampled bilinearly, ``align_corners=False``), clamped to the scene's ``[min, max]`` when
the sampler clamps, and sampled with ``D_k`` uniformly spaced hypotheses, spacing ``(hi - lo) / (D_k - 1)``.

:func:`check_previous_stage` checks what a sampler is given at its boundary: the previous stage's maps must
agree with each other and with the scene in ``B``, ``h``, ``w`` (and ``D``), and be real floating point.

Convention:
    ``r_k`` is the stage's interval ratio (4, 2, 1 on DTU) and ``Δ0`` the scene's base interval
    (:class:`mvsblocks.ranges.SceneRange`), both per batch item. Depth maps are ``(B, H, W)``.
"""

from __future__ import annotations

import abc
import inspect
from collections.abc import Mapping
from typing import Any, ClassVar, NamedTuple, Optional

import torch
import torch.nn.functional as F
from torch import nn

from mvsblocks.ranges.scene import SceneRange, uniform_hypotheses
from mvsblocks.validation import check_dim_size, check_floating, check_positive_int, check_same_shape, check_shape

__all__ = [
    "DepthRangeSampler",
    "PreviousStage",
    "RangeSample",
    "RelativeRange",
    "check_previous_stage",
    "stage_interval",
    "upsample_map",
]


class PreviousStage(NamedTuple):
    """What a sampler reads from the previous stage (all at that stage's resolution).

    Attributes:
        depth: ``(B, h, w)``.
        probability: ``(B, D_prev, h, w)``.
        hypotheses: ``(B, D_prev, h, w)`` or ``(B, D_prev)``.
        uncertainty: ``(B, h, w)`` REM output ``C``, or ``None``.
    """

    depth: torch.Tensor
    probability: torch.Tensor
    hypotheses: torch.Tensor
    uncertainty: Optional[torch.Tensor] = None


def _check_volume(prev: PreviousStage) -> None:
    """``probability (B, D, h, w)`` and ``hypotheses (B, D)``/``(B, D, h, w)`` agree with ``depth (B, h, w)``."""
    depth = prev.depth
    if prev.probability is not None:
        check_shape(prev.probability, "prev.probability", ["B", "D", "h", "w"])
        check_floating(prev.probability, "prev.probability")
        for dim, letter in ((0, "B"), (2, "h"), (3, "w")):
            check_dim_size(
                prev.probability, "prev.probability", dim, depth.shape[max(dim - 1, 0)], letter, "prev.depth"
            )
    if prev.hypotheses is not None:
        check_shape(prev.hypotheses, "prev.hypotheses", ["B", "D"], ["B", "D", "h", "w"])
        check_floating(prev.hypotheses, "prev.hypotheses")
        check_dim_size(prev.hypotheses, "prev.hypotheses", 0, depth.shape[0], "B", "prev.depth")
        if prev.hypotheses.dim() == 4:
            for dim, letter in ((2, "h"), (3, "w")):
                check_dim_size(prev.hypotheses, "prev.hypotheses", dim, depth.shape[dim - 1], letter, "prev.depth")
        if prev.probability is not None:
            D = prev.probability.shape[1]
            check_dim_size(prev.hypotheses, "prev.hypotheses", 1, D, "D", "prev.probability")


def check_previous_stage(prev: PreviousStage, scene: SceneRange) -> None:
    """Raise unless the maps of ``prev`` agree with each other and with ``scene`` (shapes only: no device sync).

    ``depth`` must be ``(B, h, w)`` with the ``B`` of ``scene``; ``uncertainty`` its shape; ``probability``
    ``(B, D, h, w)`` and ``hypotheses`` ``(B, D)`` or ``(B, D, h, w)`` of the same ``B, h, w`` and ``D``. Each
    must be a real floating-point tensor (their dtypes may differ: they are promoted, e.g. under autocast).

    Raises:
        ValueError: a shape that disagrees, naming both arguments (``prev.uncertainty`` and ``prev.depth``).
        TypeError: a bool, integer or complex map.

    Example:
        >>> scene = SceneRange.from_depth_values(torch.linspace(1.0, 2.0, 8)[None])
        >>> try:
        ...     check_previous_stage(PreviousStage(torch.ones(1, 4, 5), None, None, torch.ones(1, 8, 10)), scene)
        ... except ValueError as error:
        ...     print(error)
        `prev.uncertainty` must have the shape of `prev.depth`, (B, h, w)=(1, 4, 5), got (1, 8, 10)
    """
    check_shape(prev.depth, "prev.depth", ["B", "h", "w"])
    check_floating(prev.depth, "prev.depth")
    check_dim_size(prev.depth, "prev.depth", 0, scene.depth_min.shape[0], "B", "scene")
    if prev.uncertainty is not None:
        check_same_shape(prev.uncertainty, "prev.uncertainty", prev.depth, "prev.depth", ("B", "h", "w"))
        check_floating(prev.uncertainty, "prev.uncertainty")
    _check_volume(prev)


class RangeSample(NamedTuple):
    """A sampled range.

    Attributes:
        hypotheses: ``(B, D_k, H, W)``, uniformly spaced from ``lo`` to ``hi``.
        lo: ``(B, H, W)`` lower bound.
        hi: ``(B, H, W)`` upper bound.
    """

    hypotheses: torch.Tensor
    lo: torch.Tensor
    hi: torch.Tensor


def upsample_map(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Bilinear upsampling (``align_corners=False``, as the official code) of a map to this stage's size.

    What a sampler uses to bring the previous stage's maps (depth, ``C``, ``σ``) to its own resolution
    before it forms the range there; a map already at ``size`` is returned as is.

    Args:
        x: ``(B, h, w)`` map of the previous stage.
        size: ``(H, W)``, this stage's size.

    Returns:
        ``(B, H, W)``.

    Raises:
        ValueError: ``x`` is not ``(B, h, w)`` or ``size`` is not two positive integers.

    Example:
        >>> upsample_map(torch.tensor([[[1.0, 3.0]]]), (1, 4))
        tensor([[[1.0000, 1.5000, 2.5000, 3.0000]]])
    """
    check_shape(x, "x", ["B", "h", "w"])
    if len(size) != 2 or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in size):
        raise ValueError(f"`size` must be (H, W), two positive integers, got {size!r}")
    if tuple(x.shape[-2:]) == tuple(size):
        return x
    return F.interpolate(x.unsqueeze(1), size=tuple(size), mode="bilinear", align_corners=False).squeeze(1)


def stage_interval(interval_ratio: float, scene: SceneRange, like: torch.Tensor, factor: float = 1.0) -> torch.Tensor:
    """The stage's interval ``factor · r_k · Δ0`` per batch item, for broadcasting against ``(B, H, W)`` maps.

    Formed in float64 (as the official code forms ``Δ0``) and rounded once to ``like``'s dtype.

    Args:
        interval_ratio: ``r_k``.
        scene: the :class:`SceneRange` (its ``interval`` is ``Δ0``, ``(B,)``).
        like: a tensor whose dtype the result takes.
        factor: a constant factor (e.g. ``D_k / 2`` for a half-width).

    Returns:
        ``(B, 1, 1)``.

    Example:
        >>> scene = SceneRange.from_depth_values(torch.linspace(1.0, 2.0, 4)[None])  # Δ0 = 0.25
        >>> stage_interval(2.0, scene, torch.zeros(1), factor=4.0).flatten()
        tensor([2.])
    """
    return (factor * interval_ratio * scene.interval.double()).to(like.dtype).view(-1, 1, 1)


class DepthRangeSampler(nn.Module, abc.ABC):
    """The sampler interface.

    Args:
        num_hypotheses: ``D_k``, hypotheses per pixel.

    Attributes:
        needs_uncertainty: whether the previous stage must carry a REM uncertainty ``C``.
        config_fields: constructor arguments that :class:`mvsblocks.models.DDRNetConfig` fields supply,
            ``{argument: config field}``.

    A subclass takes ``num_hypotheses`` first; :func:`mvsblocks.ranges.make_sampler` also passes
    ``interval_ratio`` and ``clamp`` when its constructor takes them, and its other keyword arguments
    come from ``DDRNetConfig.sampler_options`` (see :meth:`option_names`).
    """

    needs_uncertainty: ClassVar[bool] = False
    config_fields: ClassVar[Mapping[str, str]] = {}
    #: the arguments every stage's sampler gets from the model config, not from ``sampler_options``
    STAGE_ARGUMENTS: ClassVar[frozenset[str]] = frozenset({"num_hypotheses", "interval_ratio", "clamp"})

    @classmethod
    def option_names(cls) -> frozenset[str]:
        """The sampler's own keyword options: its constructor arguments beyond :attr:`STAGE_ARGUMENTS`."""
        parameters = inspect.signature(cls.__init__).parameters
        kinds = (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
        return frozenset(
            name for name, p in parameters.items() if p.kind in kinds and name not in cls.STAGE_ARGUMENTS | {"self"}
        )

    @classmethod
    def config_preset(cls, num_stages: int) -> Mapping[str, Any]:
        """The :class:`mvsblocks.models.DDRNetConfig` values this sampler implies for the fields left unset.

        The default is no refined loss (``refined_loss_weights=()``): only a range learned from the
        previous stage has a use for it. :class:`mvsblocks.ranges.LearnedRange` presets DDR-Net's ``β``.
        """
        return {"refined_loss_weights": ()}

    def __init__(self, num_hypotheses: int) -> None:
        super().__init__()
        check_positive_int(num_hypotheses, "num_hypotheses")
        self.num_hypotheses = num_hypotheses

    @abc.abstractmethod
    def forward(self, prev: Optional[PreviousStage], scene: SceneRange, size: tuple[int, int]) -> RangeSample:
        """Sample ``D_k`` hypotheses per pixel at ``size = (H, W)``.

        Args:
            prev: the previous stage, or ``None`` at the first stage. Callers detach its depth and
                probability (as DDRNet does) but keep ``uncertainty`` attached, so that REM learns through
                the hypotheses.
            scene: per-item scene bounds and ``Δ0``.
            size: this stage's ``(H, W)``.
        """

    @abc.abstractmethod
    def bounds(self, prev: PreviousStage, scene: SceneRange) -> tuple[torch.Tensor, torch.Tensor]:
        """The range ``(lo, hi)`` that :meth:`forward` samples, at the previous stage's resolution ``(B, h, w)``."""


class RelativeRange(DepthRangeSampler):
    """A range ``[d - below, d + above]`` around the previous depth ``d``.

    Args:
        num_hypotheses: ``D_k``.
        interval_ratio: ``r_k``.
        clamp: clamp the range to the scene's ``[min, max]``.
    """

    def __init__(self, num_hypotheses: int, interval_ratio: float, *, clamp: bool = True) -> None:
        super().__init__(num_hypotheses)
        self.interval_ratio = float(interval_ratio)
        self.clamp = bool(clamp)

    @abc.abstractmethod
    def half_widths(
        self, prev: PreviousStage, scene: SceneRange, size: tuple[int, int]
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(below, above)``, broadcastable to ``(B, *size)``: the range is ``[d - below, d + above]``.

        Maps the widths depend on (``C``, ``σ``) are upsampled to ``size`` before they are scaled, in the
        order of operations of the official code.
        """

    def _bounds_at(self, prev: PreviousStage, scene: SceneRange, size: tuple[int, int]):
        check_previous_stage(prev, scene)
        depth = upsample_map(prev.depth, size)
        below, above = self.half_widths(prev, scene, size)
        lo, hi = depth - below, depth + above
        if not self.clamp:
            return lo, hi
        depth_min, depth_max = scene.view()
        return torch.maximum(lo, depth_min), torch.minimum(hi, depth_max)

    def bounds(self, prev: PreviousStage, scene: SceneRange) -> tuple[torch.Tensor, torch.Tensor]:
        return self._bounds_at(prev, scene, (prev.depth.shape[-2], prev.depth.shape[-1]))

    def forward(self, prev: Optional[PreviousStage], scene: SceneRange, size: tuple[int, int]) -> RangeSample:
        if prev is None:
            raise ValueError(f"{type(self).__name__} needs the previous stage; use FullRange for the first stage")
        lo, hi = self._bounds_at(prev, scene, size)
        return RangeSample(uniform_hypotheses(lo, hi, self.num_hypotheses), lo, hi)

    def extra_repr(self) -> str:
        return f"num_hypotheses={self.num_hypotheses}, interval_ratio={self.interval_ratio}, clamp={self.clamp}"
