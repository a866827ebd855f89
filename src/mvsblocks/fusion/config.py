"""The frozen settings of :func:`mvsblocks.fusion.fuse_depth_maps`.

The defaults are the official DDR-Net / CasMVSNet fusion (``filter_depth`` in their ``test.py``):
photometric confidence > 0.8, and a pixel kept when at least 3 source views agree within 1 pixel of
reprojection error and 1 % of relative depth. The one departure: by default (``min_views=None``) the
number of agreeing views adapts to the views available, ``min(3, sources checked)``, so a reference
with one or two source views can still keep pixels; ``min_views=3`` is the official rule. Every field
is a :func:`mvsblocks.settings.setting`, so the ``mvsblocks reconstruct`` flags derive from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional

from mvsblocks.settings import documented, setting

__all__ = ["DEFAULT_MIN_VIEWS", "FusionConfig"]

#: The official number of consistent source views, which ``min_views=None`` lowers to the sources available.
DEFAULT_MIN_VIEWS = 3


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
    ``|d_reprojected - d_ref| / d_ref < depth_threshold``. ``min_views=None`` (the default) asks for
    :meth:`required_views` of them: 3, or every source checked when a reference has fewer.

    Example:
        >>> FusionConfig().required_views(1), FusionConfig().required_views(8), FusionConfig(min_views=2).min_views
        (1, 3, 2)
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
    min_views: Optional[int] = setting(
        None,
        "Keep pixels with at least this many consistent source views (0: no geometric filter; default: "
        "min(3, the source views checked), so that one source view suffices when there is only one).",
    )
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
        if self.min_views is not None and not _integer(self.min_views, 0):
            raise ValueError(f"`min_views` must be an integer >= 0 or None, got {self.min_views!r}")
        if self.max_sources is not None and not _integer(self.max_sources, 1):
            raise ValueError(f"`max_sources` must be an integer >= 1 or None, got {self.max_sources!r}")
        if not isinstance(self.normals, bool):
            raise ValueError(f"`normals` must be a bool, got {self.normals!r}")

    def required_views(self, num_sources: int) -> int:
        """Consistent source views a pixel needs when ``num_sources`` are checked (see ``min_views``)."""
        if self.min_views is not None:
            return self.min_views
        return min(DEFAULT_MIN_VIEWS, int(num_sources))
