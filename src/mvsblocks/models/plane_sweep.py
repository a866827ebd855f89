"""Deprecated location of :func:`mvsblocks.baselines.plane_sweep` (it is a baseline, not a model)."""

import warnings

from mvsblocks.baselines.plane_sweep import plane_sweep

__all__ = ["plane_sweep"]

warnings.warn(
    "mvsblocks.models.plane_sweep is deprecated; import plane_sweep from mvsblocks.baselines",
    DeprecationWarning,
    stacklevel=2,
)
