"""How many depth hypotheses each in-place chunk of a cost volume holds, per aggregation.

Without autograd the cost volume is built in depth chunks of about ``CHUNK_ELEMENTS`` elements of
temporaries (the warped chunk, the sums), and never fewer than an eighth of the planes per chunk. The
aggregations that keep more temporaries per plane get proportionally smaller chunks.
"""

from __future__ import annotations

import math
from typing import Optional

__all__ = ["CHUNK_ELEMENTS", "chunk_volumes_per_plane", "depth_chunk_size"]

#: the elements of temporaries one depth chunk aims at
CHUNK_ELEMENTS = 1 << 23


def chunk_volumes_per_plane(aggregation: str, num_views: int) -> int:
    """``C``-channel volumes alive per hypothesis plane of a chunk, relative to the plain variance's.

    The visible-view variance keeps five accumulators where the plain variance keeps two (3); the
    view-weighted one holds every warped source view at once besides its sums (``V + 3``).

    Example:
        >>> chunk_volumes_per_plane("variance", 3), chunk_volumes_per_plane("view_weighted_variance", 5)
        (1, 8)
    """
    if aggregation == "visible_variance":
        return 3
    if aggregation == "view_weighted_variance":
        return num_views + 3
    return 1


def depth_chunk_size(B: int, C: int, D: int, H: int, W: int, depth_chunk: Optional[int] = None) -> int:
    """Hypotheses per chunk for ``C`` channels of ``B × H × W`` per plane: ``depth_chunk`` if given (clamped
    to ``1 .. D``), else about :data:`CHUNK_ELEMENTS` elements and at least ``ceil(D / 8)`` planes.

    Example:
        >>> depth_chunk_size(1, 8, 48, 512, 640), depth_chunk_size(1, 8, 48, 512, 640, depth_chunk=100)
        (6, 48)
    """
    if depth_chunk is not None:
        return max(1, min(int(depth_chunk), D))
    per_plane = B * C * H * W
    return max(1, min(D, max(math.ceil(D / 8), CHUNK_ELEMENTS // max(per_plane, 1))))
