"""The frozen settings of :func:`mvsblocks.fusion.fuse_depth_maps`.

The defaults are the official DDR-Net / CasMVSNet fusion (``filter_depth`` in their ``test.py``):
photometric confidence > 0.8, and a pixel kept when at least 3 source views agree within 1 pixel of
reprojection error and 1 % of relative depth. Every field is a :func:`mvsblocks.settings.setting`, so
the ``mvsblocks reconstruct`` flags derive from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional

from mvsblocks.settings import documented, setting

__all__ = ["FusionConfig"]


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _integer(value: Any, minimum: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= minimum


@documented
@dataclass(frozen=True)
class FusionConfig:
    """Filtering and fusion thresholds (official defaults).

    A reference pixel is kept when its confidence is ``> conf_threshold`` and at least ``min_views`` of
    its source views are consistent with it: ``reprojection error < pixel_threshold`` pixels and
    ``|d_reprojected - d_ref| / d_ref < depth_threshold``.

    Example:
        >>> FusionConfig().min_views, FusionConfig(min_views=2).min_views
        (3, 2)
        >>> FusionConfig(pixel_threshold=0.0)
        Traceback (most recent call last):
        ...
        ValueError: `pixel_threshold` must be a finite number > 0, got 0.0
    """

    conf_threshold: float = setting(0.8, "Keep pixels whose photometric confidence is > this (0 keeps all).")
    pixel_threshold: float = setting(
        1.0, "A source view is consistent when the ref->src->ref reprojection error is < this (pixels)."
    )
    depth_threshold: float = setting(
        0.01, "... and the relative depth difference |d_reprojected - d_ref| / d_ref is < this."
    )
    min_views: int = setting(3, "Keep pixels with at least this many consistent source views (0: no geometric filter).")
    max_sources: Optional[int] = setting(
        None, "Check at most this many source views of each pair list (default: all of them)."
    )
    normals: bool = setting(False, "Estimate per-point normals from the fused depth map's gradients.")

    def __post_init__(self) -> None:
        if not _number(self.conf_threshold):
            raise ValueError(f"`conf_threshold` must be a finite number, got {self.conf_threshold!r}")
        for name in ("pixel_threshold", "depth_threshold"):
            value = getattr(self, name)
            if not (_number(value) and value > 0):
                raise ValueError(f"`{name}` must be a finite number > 0, got {value!r}")
        if not _integer(self.min_views, 0):
            raise ValueError(f"`min_views` must be an integer >= 0, got {self.min_views!r}")
        if self.max_sources is not None and not _integer(self.max_sources, 1):
            raise ValueError(f"`max_sources` must be an integer >= 1 or None, got {self.max_sources!r}")
        if not isinstance(self.normals, bool):
            raise ValueError(f"`normals` must be a bool, got {self.normals!r}")
