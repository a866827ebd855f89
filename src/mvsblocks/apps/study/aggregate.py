"""The study's statistics: range-length histograms, coverage-versus-length curves, mean ± spread over seeds.

- :func:`length_histogram`: shares of pixels per bin of :data:`LENGTH_BINS` (range length in ``Δ0``).
- :func:`coverage_curve`: each pixel's range scaled about its centre by the factors
  :data:`CURVE_FACTORS`; for each factor the mean length and the coverage. A sampler whose ranges are
  better placed reaches a coverage at a shorter mean length, so the curves compare samplers at equal
  length, which a single (length, coverage) point cannot.
- :func:`mean_spread`: mean, sample standard deviation (the spread), min, max and count of the seeds'
  values, ``None`` entries (e.g. no fused cloud) left out.
- :func:`aggregate_runs`: :func:`mean_spread` of every scalar metric of a variant's runs, and the
  seed-mean of its histograms and curves.
- :func:`difference`: whether two variants' means differ by more than twice the standard error of the
  difference (Welch's ``√(s_a²/n_a + s_b²/n_b)``).

Example:
    >>> mean_spread([1.0, 2.0, 3.0])
    {'mean': 2.0, 'std': 1.0, 'min': 1.0, 'max': 3.0, 'n': 3}
    >>> mean_spread([None, 4.0])["n"]
    1
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, Optional

import torch

__all__ = [
    "CURVE_FACTORS",
    "LENGTH_BINS",
    "aggregate_runs",
    "coverage_at_length",
    "coverage_curve",
    "difference",
    "length_histogram",
    "mean_spread",
]

#: bin edges of the range-length histograms, in initial plane intervals Δ0 (log-spaced, 0.05 .. 200)
LENGTH_BINS: tuple[float, ...] = tuple(round(0.05 * 10 ** (k / 10), 6) for k in range(37))
#: scale factors of the coverage-versus-length curves (log-spaced, 1/8 .. 8)
CURVE_FACTORS: tuple[float, ...] = tuple(round(2 ** (k / 4), 6) for k in range(-12, 13))


def length_histogram(lengths: torch.Tensor, edges: Sequence[float] = LENGTH_BINS) -> list[float]:
    """Shares of ``lengths`` (any shape) in each bin ``[edges[i], edges[i+1])``; outside ones join the end bins.

    Example:
        >>> length_histogram(torch.tensor([0.5, 1.5, 1.7, 99.0]), (0.0, 1.0, 2.0))
        [0.25, 0.75]
    """
    values = lengths.detach().double().flatten()
    if values.numel() == 0:
        return [0.0] * (len(edges) - 1)
    inner = torch.tensor(edges[1:-1], dtype=torch.float64)
    index = torch.bucketize(values, inner, right=True)
    counts = torch.bincount(index, minlength=len(edges) - 1)
    return [float(c) / values.numel() for c in counts]


def coverage_curve(
    lo: torch.Tensor, hi: torch.Tensor, gt: torch.Tensor, factors: Sequence[float] = CURVE_FACTORS
) -> dict[str, list[float]]:
    """Mean length and coverage of the ranges ``[lo, hi]`` scaled about their centres by each factor.

    Args:
        lo, hi, gt: per-pixel bounds and truth, the same shape (e.g. in ``Δ0``).
        factors: the scale factors (1 is the range itself).

    Returns:
        ``{"factor": [...], "length": [...], "coverage": [...]}``; all zeros when there is no pixel.

    Example:
        >>> lo, hi, gt = torch.tensor([-1.0, -1.0]), torch.tensor([1.0, 1.0]), torch.tensor([0.5, 1.5])
        >>> curve = coverage_curve(lo, hi, gt, (1.0, 2.0))
        >>> curve["length"], curve["coverage"]
        ([2.0, 4.0], [0.5, 1.0])
    """
    lo, hi, gt = (t.detach().double().flatten() for t in (lo, hi, gt))
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    offset = (gt - centre).abs()
    length, coverage = [], []
    for factor in factors:
        if gt.numel() == 0:
            length.append(0.0)
            coverage.append(0.0)
            continue
        length.append(float(2 * factor * half.mean()))
        coverage.append(float((offset <= factor * half).double().mean()))
    return {"factor": [float(f) for f in factors], "length": length, "coverage": coverage}


def coverage_at_length(curve: Mapping[str, Sequence[float]], length: float) -> float:
    """The coverage a :func:`coverage_curve` reaches at mean length ``length``: linear in ``log(length)``
    between the two nearest points, clamped to the curve's ends.

    Example:
        >>> curve = {"length": [1.0, 4.0], "coverage": [0.2, 0.6]}
        >>> coverage_at_length(curve, 2.0), coverage_at_length(curve, 100.0)
        (0.4, 0.6)
    """
    lengths, coverages = list(curve["length"]), list(curve["coverage"])
    if not lengths or not math.isfinite(length) or length <= 0:
        raise ValueError(f"`length` must be a finite number > 0 and `curve` non-empty, got {length!r}")
    if length <= lengths[0]:
        return float(coverages[0])
    for (l0, c0), (l1, c1) in zip(zip(lengths, coverages), zip(lengths[1:], coverages[1:])):
        if l0 <= length <= l1:
            t = 0.0 if l1 == l0 else (math.log(length) - math.log(l0)) / (math.log(l1) - math.log(l0))
            return float(c0 + t * (c1 - c0))
    return float(coverages[-1])


def mean_spread(values: Sequence[Optional[float]]) -> dict[str, Any]:
    """Mean, sample std (0 for one value), min, max and count of the non-``None`` ``values``.

    All ``None`` (or empty) gives ``None`` statistics and ``n = 0``.
    """
    kept = [float(v) for v in values if v is not None]
    if not kept:
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0}
    mean = sum(kept) / len(kept)
    var = sum((v - mean) ** 2 for v in kept) / (len(kept) - 1) if len(kept) > 1 else 0.0
    return {"mean": mean, "std": math.sqrt(var), "min": min(kept), "max": max(kept), "n": len(kept)}


def _mean_lists(lists: Sequence[Sequence[float]]) -> list[float]:
    return [sum(column) / len(column) for column in zip(*lists)]


def aggregate_runs(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One variant's statistics over its runs (the seeds).

    Scalar metrics (numbers or ``None``) become :func:`mean_spread` dicts, histograms (lists) the mean
    list, curves (dicts of lists) the dict of mean lists.

    Raises:
        ValueError: no records, or records with different metrics.

    Example:
        >>> out = aggregate_runs([{"mae": 1.0, "h": [0.5, 0.5]}, {"mae": 3.0, "h": [1.0, 0.0]}])
        >>> out["mae"]["mean"], round(out["mae"]["std"] ** 2, 9), out["h"]
        (2.0, 2.0, [0.75, 0.25])
    """
    if not records:
        raise ValueError("`records` must hold at least one run")
    keys = set(records[0])
    if any(set(r) != keys for r in records):
        raise ValueError("`records` must all have the same metrics")
    out: dict[str, Any] = {}
    for key in records[0]:
        values = [r[key] for r in records]
        if isinstance(values[0], Mapping):
            out[key] = {k: _mean_lists([v[k] for v in values]) for k in values[0]}
        elif isinstance(values[0], (list, tuple)):
            out[key] = _mean_lists(values)
        else:
            out[key] = mean_spread(values)
    return out


def difference(a: Mapping[str, Any], b: Mapping[str, Any]) -> dict[str, Any]:
    """``a − b`` of two :func:`mean_spread` dicts, its standard error and whether it exceeds twice that.

    Example:
        >>> difference(mean_spread([1.0, 1.2, 1.1]), mean_spread([2.0, 2.1, 1.9]))["exceeds"]
        True
        >>> difference(mean_spread([1.0, 3.0]), mean_spread([2.0, 2.5]))["exceeds"]
        False
    """
    if not a["n"] or not b["n"]:
        return {"delta": None, "se": None, "exceeds": False}
    delta = a["mean"] - b["mean"]
    se = math.sqrt(a["std"] ** 2 / a["n"] + b["std"] ** 2 / b["n"])
    return {"delta": delta, "se": se, "exceeds": bool(abs(delta) > 2 * se)}
