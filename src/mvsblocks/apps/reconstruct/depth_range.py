"""The depth range of each view of a COLMAP input: the sparse points it observes, then a probe if open.

COLMAP keeps only well-triangulated points (about 1.5° of triangulation angle and more), so on narrow
baselines the far scene often has no sparse point at all, and a range read from the points stops short
of the background. The rule here:

1. **Sparse range.** The camera-z of the points the view observes: the 1st and 99th percentiles ``P1``,
   ``P99``, widened on each side by :data:`SPREAD_MARGIN` (10 %) of their spread
   ``w = max(P99 − P1, 0.01 P99)``, never below ``P1 / 2`` (the importer's rule,
   :func:`~mvsblocks.io.import_colmap`). COLMAP's dense stereo widens by 25 % of the depth instead;
   that margin costs the network precision (its later stages' ranges scale with the sweep's length: the
   COLMAP example's overall error rose from 0.97 to 1.19 mm with it), and the probe below covers what the
   points miss.
2. **Open or closed.** The view is *open* when the points leave a part of the image empty (fewer than
   :data:`CLOSED_COVERAGE` of the cells of a :data:`GRID` × :data:`GRID` grid over the image hold a
   point) or when a few points lie far beyond the bulk (the farthest beyond :data:`FAR_TAIL` × P99).
3. **Probe (open views only).** The depth estimator runs once on the view at a small size
   (:data:`PROBE_SIZE`, with :data:`PROBE_VIEWS` views) over a range that reaches near infinity: from
   half the sparse near bound to :data:`PROBE_FAR` times it, sampled in inverse depth (so a far bound
   near infinity costs few planes).
   The pixels the probe trusts (range-aware confidence above :data:`PROBE_CONFIDENCE`, see
   :mod:`~mvsblocks.apps.range_confidence`) give their 2nd and 98th depth percentiles, widened by
   :data:`MARGIN`; the view's range is the union of the sparse range and that one.

``depth_range=(near, far)`` (``--depth-range NEAR FAR``) replaces all of this for every view. Each
choice is recorded as a :class:`ViewRange` (``reconstruct.json`` lists them).
"""

from __future__ import annotations

from typing import NamedTuple, Optional

import numpy as np
import torch

__all__ = [
    "CLOSED_COVERAGE",
    "FAR_TAIL",
    "GRID",
    "MARGIN",
    "PROBE_CONFIDENCE",
    "PROBE_FAR",
    "PROBE_FAR_LINEAR",
    "PROBE_SIZE",
    "PROBE_VIEWS",
    "SPREAD_MARGIN",
    "SparseEvidence",
    "ViewRange",
    "probe_extent",
    "probe_planes",
    "sparse_evidence",
    "view_range",
]

#: The relative widening of each bound of the probe's extent.
MARGIN = 0.25
#: The sparse range's widening on each side, as a share of the spread of the points' depths.
SPREAD_MARGIN = 0.1
#: Cells per side of the coverage grid.
GRID = 8
#: A view is closed when at least this share of the grid cells hold a sparse point.
CLOSED_COVERAGE = 0.75
#: ... and its farthest point lies within this multiple of the 99th percentile.
FAR_TAIL = 1.5
#: The probe's far bound over its near bound (1 % of the near disparity at the far end), for estimators
#: whose first stage samples in inverse depth (the shipped network, the plane sweep).
PROBE_FAR = 100.0
#: ... and for networks whose first stage samples uniformly in depth (e.g. official checkpoints).
PROBE_FAR_LINEAR = 8.0
#: The probe's longest image side (pixels), at most the run's ``max_size``.
PROBE_SIZE = 128
#: The views of a probe batch: the reference and its best sources, at most the run's ``num_views``.
PROBE_VIEWS = 3
#: Pixels of the probe with a range-aware confidence above this set the range.
PROBE_CONFIDENCE = 0.3


class SparseEvidence(NamedTuple):
    """What the sparse points say about one view's depths.

    Attributes:
        lo: ``max(P1 − 0.1 w, P1 / 2)`` of the points' camera-z (``w`` the spread, see the module).
        hi: ``P99 + 0.1 w``.
        points: points in front of the camera.
        coverage: share of the :data:`GRID` × :data:`GRID` image cells holding a point.
        farthest: the largest camera-z.
        open: the points leave part of the image empty or trail far beyond the bulk (see the module).
    """

    lo: float
    hi: float
    points: int
    coverage: float
    farthest: float
    open: bool


class ViewRange(NamedTuple):
    """The depth range a view is reconstructed with, and how it was chosen.

    Attributes:
        lo: the near bound (scene units).
        hi: the far bound.
        how: ``"sparse"``, ``"sparse+probe"``, ``"depth_range"`` (given) or ``"cams"`` (an
            evaluation-layout scan's own cams).
        sparse: the :class:`SparseEvidence`, or ``None``.
        probe: the probe's ``(lo, hi)`` extent, or ``None`` when there was no probe (or it trusted no pixel).
    """

    lo: float
    hi: float
    how: str
    sparse: Optional[SparseEvidence] = None
    probe: Optional[tuple[float, float]] = None

    def to_json(self) -> dict:
        """A JSON-ready dict."""
        out = {"range": [self.lo, self.hi], "how": self.how}
        if self.sparse is not None:
            out["sparse"] = self.sparse._asdict()
        out["probe"] = None if self.probe is None else list(self.probe)
        return out


def sparse_evidence(depths: np.ndarray, pixels: np.ndarray, width: int, height: int, name: str) -> SparseEvidence:
    """The :class:`SparseEvidence` of the points a view observes.

    Args:
        depths: ``(P,)`` camera-z of the observed points.
        pixels: ``(P, 2)`` their ``(x, y)`` image positions (any pixel-centre convention).
        width: the image width (pixels).
        height: the image height.
        name: the view's name, for the error.

    Raises:
        ValueError: no observed point lies in front of the camera (naming the view).

    Example:
        >>> z = np.linspace(10.0, 20.0, 101)
        >>> xy = np.stack(np.meshgrid(np.arange(0, 64, 4.0), np.arange(0, 64, 4.0)), -1).reshape(-1, 2)[:101]
        >>> e = sparse_evidence(z, xy, 64, 64, "view 0")
        >>> round(e.lo, 3), round(e.hi, 3), e.open   # the points fill only the top of the image
        (9.12, 20.88, True)
    """
    depths = np.asarray(depths, dtype=np.float64).reshape(-1)
    pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    front = np.isfinite(depths) & (depths > 0)
    if not front.any():
        raise ValueError(f"{name}: no sparse point lies in front of the camera; pass `depth_range` (--depth-range)")
    z, xy = depths[front], pixels[front]
    p1, p99 = np.percentile(z, (1.0, 99.0))
    cx = np.clip((xy[:, 0] / width * GRID).astype(int), 0, GRID - 1)
    cy = np.clip((xy[:, 1] / height * GRID).astype(int), 0, GRID - 1)
    coverage = len(set(zip(cx.tolist(), cy.tolist()))) / GRID**2
    farthest = float(z.max())
    is_open = bool(coverage < CLOSED_COVERAGE or farthest > FAR_TAIL * p99)
    spread = max(p99 - p1, 0.01 * p99)
    lo, hi = max(p1 - SPREAD_MARGIN * spread, 0.5 * p1), p99 + SPREAD_MARGIN * spread
    return SparseEvidence(float(lo), float(hi), int(z.size), coverage, farthest, is_open)


def probe_planes(evidence: SparseEvidence, num: int, far: float = PROBE_FAR) -> torch.Tensor:
    """The probe's ``(num,)`` float32 hypotheses: uniform in inverse depth over ``[lo / 2, far · lo / 2]``.

    Example:
        >>> e = SparseEvidence(10.0, 20.0, 50, 0.5, 20.0, True)
        >>> planes = probe_planes(e, 4)
        >>> [round(float(p), 2) for p in planes]
        [5.0, 7.46, 14.71, 500.0]
    """
    near = evidence.lo / 2
    inverse = torch.linspace(1.0 / near, 1.0 / (far * near), num, dtype=torch.float64)
    return (1.0 / inverse).to(torch.float32)


def probe_extent(depth: torch.Tensor, confidence: torch.Tensor) -> Optional[tuple[float, float]]:
    """``(lo, hi)`` of the probe's trusted pixels: their 2nd/98th depth percentiles widened by :data:`MARGIN`.

    Args:
        depth: ``(H, W)`` the probe's depth.
        confidence: ``(H, W)`` its range-aware confidence (0 at the range bounds).

    Returns:
        ``None`` when fewer than 1 % of the pixels (and fewer than 16) are trusted.

    Example:
        >>> depth = torch.linspace(10, 30, 100).view(10, 10)
        >>> lo, hi = probe_extent(depth, torch.ones(10, 10))
        >>> round(lo, 2), round(hi, 2)
        (7.8, 37.0)
    """
    trusted = (confidence > PROBE_CONFIDENCE) & torch.isfinite(depth) & (depth > 0)
    count = int(trusted.sum())
    if count < max(16, 0.01 * depth.numel()):
        return None
    values = depth[trusted].double()
    lo, hi = torch.quantile(values, torch.tensor([0.02, 0.98], dtype=torch.float64)).tolist()
    return (1 - MARGIN) * lo, (1 + MARGIN) * hi


def view_range(evidence: SparseEvidence, probe: Optional[tuple[float, float]]) -> ViewRange:
    """The view's range: the sparse range, widened to the probe's extent when there was one.

    Example:
        >>> e = SparseEvidence(10.0, 20.0, 50, 0.5, 20.0, True)
        >>> view_range(e, (12.0, 80.0))[:3]
        (10.0, 80.0, 'sparse+probe')
        >>> view_range(e, None)[:3]
        (10.0, 20.0, 'sparse')
    """
    if probe is None:
        return ViewRange(evidence.lo, evidence.hi, "sparse", evidence, None)
    lo, hi = min(evidence.lo, probe[0]), max(evidence.hi, probe[1])
    return ViewRange(float(lo), float(hi), "sparse+probe", evidence, (float(probe[0]), float(probe[1])))
