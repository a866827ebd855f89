"""Classical baselines with no learned weights, built from the library's blocks."""

from mvsblocks.baselines.plane_sweep import plane_sweep

__all__ = ["plane_sweep"]
