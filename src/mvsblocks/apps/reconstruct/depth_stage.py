"""Per-view depth estimation: batch a reference with its sources, run the estimator, write the maps.

The estimator is the network or the classical plane sweep (:mod:`mvsblocks.apps.reconstruct.estimators`,
on the interface of :mod:`mvsblocks.apps.estimators`).

Each view's files (:class:`~mvsblocks.apps.reconstruct.out_dir.OutputPaths`) are written atomically, the
depth map last; a view whose files all exist is skipped, so an interrupted run resumes where it stopped.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Callable, Iterable, NamedTuple, Optional, Sequence

import torch

from mvsblocks.apps.range_confidence import range_aware_confidence
from mvsblocks.apps.reconstruct.out_dir import OutputPaths
from mvsblocks.apps.reconstruct.previews import colorize_depth
from mvsblocks.apps.reconstruct.views import SceneViews, ViewBatch
from mvsblocks.baselines import match_confidence
from mvsblocks.io import ViewPair, write_cam, write_image, write_pfm
from mvsblocks.models import DDRNetOutput
from mvsblocks.ranges import upsample_map

__all__ = ["DepthStageResult", "Estimate", "network_confidence", "run_depth_stage"]

logger = logging.getLogger(__name__)

Progress = Callable[..., Iterable]
#: The source views (the first of ``pair.txt``) and the planes of the range the match check compares with.
MATCH_SOURCES, MATCH_PLANES = 2, 8
#: ``estimate(batch) -> (depth, confidence)``, both ``(H, W)`` float32 on the CPU.
Estimate = Callable[[ViewBatch], tuple[torch.Tensor, torch.Tensor]]


class DepthStageResult(NamedTuple):
    """Which views have depth maps.

    Attributes:
        done: view ids with complete outputs, in ``pair.txt`` order.
        skipped: how many of them an earlier run had written.
    """

    done: list[int]
    skipped: int


def network_confidence(out: DDRNetOutput, batch: ViewBatch) -> torch.Tensor:
    """``(H, W)`` the confidence a reconstruction gives the network's final depth (float32, CPU).

    The geometric mean of every stage's photometric confidence (bilinearly upsampled to the final size)
    and of the classical match check of the final depth against :data:`MATCH_PLANES` planes of the first
    stage's range in the best :data:`MATCH_SOURCES` source views (:func:`~mvsblocks.baselines.match_confidence`),
    zeroed where the first stage's probability piles up
    at an end of its sweep or the depth sits at a bound of the range
    (:func:`~mvsblocks.apps.range_confidence.range_aware_confidence`).

    Why: the last stage's own confidence (the probability mass of 4 of its few, closely spaced planes) is
    high almost everywhere, so it hardly ranks errors (AUROC 0.50 on the held-out panel); the coarse
    stages say whether the match was unique over the scene's range, and the match check adds the images'
    evidence (texture-less and noisy patches, where every depth matches alike). See
    ``docs/benchmarks.md`` (risk-coverage).
    """
    depth = out.depth[0].float().cpu()
    size = tuple(depth.shape)
    first = out.stages[0]
    planes = first.hypotheses[0, :, 0, 0].float().cpu()
    factors = [upsample_map(stage.photometric_confidence[:1].float().cpu(), size)[0] for stage in out.stages]
    views = slice(0, 1 + MATCH_SOURCES)  # the reference and its best sources (pair.txt order)
    images = batch.imgs[:, views].float()
    proj = batch.cameras.projection_matrices()[:, views].float()
    factors.append(match_confidence(images, proj, depth[None], planes[:1], planes[-1:], MATCH_PLANES)[0])
    product = torch.stack(factors).clamp(0.0, 1.0).log().mean(dim=0).exp()
    return range_aware_confidence(product, depth, planes, first.probability[0].float().cpu())


def _write_view(paths: OutputPaths, batch: ViewBatch, depth: torch.Tensor, confidence: torch.Tensor) -> None:
    write_image(paths.image, batch.reference.image.permute(1, 2, 0), overwrite=True)
    write_cam(paths.cam, batch.cam, overwrite=True)
    write_pfm(paths.confidence, confidence.numpy(), overwrite=True)
    write_image(paths.preview, colorize_depth(depth), overwrite=True)
    write_pfm(paths.depth, depth.numpy(), overwrite=True)  # last: the view is complete once it exists


def _wrap(progress: Optional[Progress], iterable: Iterable, **kwargs: Any) -> Iterable:
    return iterable if progress is None else progress(iterable, **kwargs)


def run_depth_stage(
    estimate: Estimate,
    views: SceneViews,
    out_dir: Path,
    num_views: int,
    progress: Optional[Progress] = None,
    pairs: Optional[Sequence[ViewPair]] = None,
) -> DepthStageResult:
    """Estimate and write the depth map of every view of ``views`` (or of ``pairs``) that lacks one.

    Args:
        estimate: ``estimate(batch) -> (depth, confidence)``, e.g. ``functools.partial(estimate_view,
            estimator)`` (:func:`~mvsblocks.apps.reconstruct.estimators.estimate_view`).
        views: the scene.
        out_dir: the output folder.
        num_views: the reference plus at most ``num_views − 1`` source views per batch.
        progress: optional ``progress(iterable, **tqdm_kwargs)`` around the loop over views.
        pairs: the reference views to do, in order (default ``views.pairs``, every view): one rank's
            share of a sharded run (:mod:`mvsblocks.apps.reconstruct.sharding`).

    Returns:
        The views with depth maps; views without any source view are left out (with a warning).
    """
    done, skipped = [], 0
    pairs = list(views.pairs if pairs is None else pairs)
    for pair in _wrap(progress, pairs, desc="depth maps", unit="view", total=len(pairs)):
        paths = OutputPaths.of(out_dir, pair.ref_view)
        if paths.complete():
            done.append(pair.ref_view)
            skipped += 1
            continue
        if not pair.src_views:
            logger.warning("view %d has no source view in pair.txt; it gets no depth map", pair.ref_view)
            continue
        batch = views.batch(pair, num_views)
        depth, confidence = estimate(batch)
        _write_view(paths, batch, depth, confidence)
        done.append(pair.ref_view)
        logger.debug("view %d: depth map %s", pair.ref_view, tuple(depth.shape))
    return DepthStageResult(done, skipped)
