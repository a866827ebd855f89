"""Non-finite losses, gradients and weights: find them, agree on them over the ranks, undo a step's forward.

A training step goes ``snapshot buffers → forward → backward → check → optimiser step → check weights``.
:class:`StepGuard` makes the checks: the loss, every gradient and every buffer (BatchNorm statistics,
updated by the forward) must be finite before the optimiser steps, and every weight after it. The
verdict is all-reduced, so in a DistributedDataParallel run every rank skips or stops at the same step
(a rank that raised alone would leave the others waiting in a collective). A step found bad gets its
buffers back from the snapshot and its gradients dropped, so the model is exactly what it was before it.

Example:
    >>> nonfinite_names([("a", torch.ones(2)), ("b", torch.tensor([1.0, float("nan")])), ("c", None)])
    ['b']
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Optional

import torch
from torch import nn

from mvsblocks.apps.training.distributed import DistContext, all_reduce_sum

__all__ = ["NonFiniteError", "StepGuard", "nonfinite_names"]


class NonFiniteError(FloatingPointError):
    """A non-finite loss, gradient or weight stopped training (or would have been saved).

    Attributes:
        recoverable: whether the model still holds the last good state (the step was undone); False when
            the weights themselves became non-finite.
    """

    def __init__(self, message: str, recoverable: bool = False) -> None:
        super().__init__(message)
        self.recoverable = recoverable


def nonfinite_names(named: Iterable[tuple[str, Optional[torch.Tensor]]]) -> list[str]:
    """The names of the floating-point tensors that hold NaN or ±inf (``None`` entries are skipped; one sync)."""
    items = [(name, t) for name, t in named if isinstance(t, torch.Tensor) and t.is_floating_point()]
    if not items:
        return []
    finite = torch.stack([torch.isfinite(t).all() for _, t in items])
    if bool(finite.all()):
        return []
    return [name for (name, _), ok in zip(items, finite.tolist()) if not ok]


class StepGuard:
    """The finiteness checks of one model's training steps (see the module docstring)."""

    def __init__(self, model: nn.Module, ctx: DistContext) -> None:
        self.model, self.ctx = model, ctx
        self.saved: list[torch.Tensor] = []

    def snapshot(self) -> None:
        """Remember the buffers before the forward (it updates the BatchNorm statistics)."""
        self.saved = [b.detach().clone() for b in self.model.buffers()]

    @torch.no_grad()
    def undo(self) -> None:
        """Restore the buffers of :meth:`snapshot` and drop the gradients."""
        for buffer, saved in zip(self.model.buffers(), self.saved):
            buffer.copy_(saved)
        for parameter in self.model.parameters():
            parameter.grad = None

    def agree(self, bad: bool) -> bool:
        """Whether any rank found a problem (all-reduced; this rank's verdict in one process)."""
        if not self.ctx.distributed:
            return bad
        return bool(all_reduce_sum(torch.tensor([float(bad)], dtype=torch.float64), self.ctx)[0] > 0)

    def step_problem(self, loss: torch.Tensor) -> Optional[str]:
        """What is not finite after the backward (loss, gradients, buffers) on any rank, or ``None``."""
        problem = None
        if not bool(torch.isfinite(loss.detach()).all()):
            problem = f"loss ({float(loss.detach())})"
        else:
            grads = nonfinite_names((n, p.grad) for n, p in self.model.named_parameters())
            buffers = [] if grads else nonfinite_names(self.model.named_buffers())
            if grads or buffers:
                problem = f"gradients of {grads[:5]}" if grads else f"buffers {buffers[:5]}"
        if self.agree(problem is not None):
            return problem or "loss or gradients on another rank"
        return None

    def weights_problem(self) -> Optional[str]:
        """Which weights are not finite after the optimiser step (on any rank), or ``None``."""
        bad = nonfinite_names(self.model.named_parameters())
        if self.agree(bool(bad)):
            return f"weights {bad[:5]}" if bad else "weights on another rank"
        return None
