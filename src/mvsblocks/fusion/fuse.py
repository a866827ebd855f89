"""Depth-map fusion: photometric and multi-view geometric filtering, depth averaging, a coloured cloud.

This re-derives the official DDR-Net/CasMVSNet ``filter_depth``: a reference pixel is kept when its
confidence is ``> conf_threshold`` and at least ``min_views`` of the views in its pair list are
geometrically consistent with it (by default three, or every source of a shorter list:
:meth:`FusionConfig.required_views <mvsblocks.fusion.FusionConfig.required_views>`;
:mod:`mvsblocks.fusion.consistency`). Its fused depth is the mean of the reference depth and the
reprojected depths ``d'`` of the consistent sources; it is lifted to the world and coloured from the reference image.

Memory is bounded by one reference view plus one source view at a time: ``views`` is indexed only when
a view is needed (a lazy sequence loading from disk works) and each view is released after use. Only
the photometrically valid reference pixels are checked against the sources.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Iterator, Sequence
from typing import Any, Callable, NamedTuple, Optional

import torch
from kornia.geometry import create_meshgrid

from mvsblocks.fusion.config import FusionConfig
from mvsblocks.fusion.consistency import consistent_depths, valid_depth
from mvsblocks.fusion.normals import depth_normals
from mvsblocks.geometry import depth_to_points
from mvsblocks.io.ply import PointCloud, empty_cloud
from mvsblocks.validation import check_floating, check_shape

__all__ = [
    "FilterCounts",
    "FusionResult",
    "FusionView",
    "check_pairs",
    "check_view",
    "fuse_and_count",
    "fuse_depth_maps",
    "fuse_view",
    "fuse_views",
]


class FusionView(NamedTuple):
    """One view to fuse; its maps share one resolution ``(H, W)``.

    Attributes:
        depth: ``(H, W)`` float camera-z depth; ``0`` or non-finite means no depth.
        confidence: ``(H, W)`` photometric confidence in ``[0, 1]``.
        image: ``(3, H, W)`` float RGB in ``[0, 1]`` (the colours of the points).
        intrinsics: ``K (3, 3)`` at ``(H, W)``, integer pixel centres (library convention).
        extrinsics: world→camera ``(4, 4)``, OpenCV axes.
    """

    depth: torch.Tensor
    confidence: torch.Tensor
    image: torch.Tensor
    intrinsics: torch.Tensor
    extrinsics: torch.Tensor


logger = logging.getLogger(__name__)

Progress = Callable[..., Any]


def check_view(view: Any, name: str = "view") -> FusionView:
    """Return ``view`` as a :class:`FusionView` after checking its shapes and dtypes.

    Floating dtypes only; float16 and bfloat16 fields are upcast to float32 (documented upcast).
    """
    try:
        view = FusionView(view.depth, view.confidence, view.image, view.intrinsics, view.extrinsics)
    except AttributeError as error:
        raise TypeError(f"`{name}` must be a FusionView, got {type(view).__name__}") from error
    check_shape(view.depth, f"{name}.depth", ["H", "W"])
    H, W = (str(s) for s in view.depth.shape)
    check_shape(view.confidence, f"{name}.confidence", [H, W])
    check_shape(view.image, f"{name}.image", ["3", H, W])
    check_shape(view.intrinsics, f"{name}.intrinsics", ["3", "3"])
    check_shape(view.extrinsics, f"{name}.extrinsics", ["4", "4"])
    for field in FusionView._fields:
        check_floating(getattr(view, field), f"{name}.{field}")
    return FusionView(*(_at_least_float32(t) for t in view))


def _at_least_float32(tensor: torch.Tensor) -> torch.Tensor:
    """Half-precision maps are upcast to float32 (the geometry inverts matrices, which float16 cannot)."""
    return tensor.float() if tensor.dtype in (torch.float16, torch.bfloat16) else tensor


def check_pairs(pairs: Sequence[Sequence[int]], num_views: int) -> None:
    """Raise ``ValueError`` unless ``pairs[i]`` lists distinct source indices in ``[0, V)``, none ``i``."""
    if len(pairs) != num_views:
        raise ValueError(f"`pairs` must have one source list per view (V={num_views}), got {len(pairs)}")
    for i, sources in enumerate(pairs):
        sources = list(sources)
        bad = [j for j in sources if isinstance(j, bool) or not isinstance(j, int) or not 0 <= j < num_views]
        if bad or i in sources or len(set(sources)) != len(sources):
            raise ValueError(
                f"`pairs[{i}]` must list distinct view indices in [0, {num_views}) other than {i}, got {sources}"
            )


class FilterCounts(NamedTuple):
    """What the filters of fusion removed, in pixels, each counted by the first filter that drops it.

    Attributes:
        pixels: reference pixels looked at.
        no_depth: without a depth (``0`` or non-finite).
        low_confidence: confidence ``<= conf_threshold`` (``--conf-threshold``); a range-aware confidence
            is 0 at the bounds of the depth range, so these pixels count here too.
        inconsistent: fewer consistent source views than required (``--min-views``, ``--pixel-threshold``,
            ``--depth-threshold``).
        kept: the fused points.
    """

    pixels: int = 0
    no_depth: int = 0
    low_confidence: int = 0
    inconsistent: int = 0
    kept: int = 0

    @classmethod
    def total(cls, counts: Iterable[FilterCounts]) -> FilterCounts:
        """The sum of ``counts`` field by field (all zero for none).

        Example:
            >>> FilterCounts.total([FilterCounts(4, 1, 1, 0, 2), FilterCounts(4, 0, 0, 1, 3)])
            FilterCounts(pixels=8, no_depth=1, low_confidence=1, inconsistent=1, kept=5)
        """
        return cls(*(sum(column) for column in zip(*counts)))

    def largest_filter(self) -> tuple[str, str]:
        """``(field, flag)`` of the filter that removed the most pixels (the flag to loosen)."""
        flags = {"no_depth": "--depth-range", "low_confidence": "--conf-threshold", "inconsistent": "--min-views"}
        field = max(flags, key=lambda name: getattr(self, name))
        return field, flags[field]


class FusionResult(NamedTuple):
    """A fused cloud, what each filter removed, and the consistent views required (:func:`fuse_and_count`).

    Attributes:
        cloud: the :class:`PointCloud`.
        counts: :class:`FilterCounts`, summed over the reference views.
        required_views: the distinct numbers of consistent source views the references needed, sorted
            (:meth:`FusionConfig.required_views <mvsblocks.fusion.FusionConfig.required_views>`).
    """

    cloud: PointCloud
    counts: FilterCounts
    required_views: tuple[int, ...] = ()


def _config(config: Optional[FusionConfig]) -> FusionConfig:
    if config is None:
        return FusionConfig()
    if not isinstance(config, FusionConfig):
        raise TypeError(f"`config` must be a FusionConfig, got {type(config).__name__}")
    return config


def _colors(image: torch.Tensor, keep: torch.Tensor) -> torch.Tensor:
    rgb = image.permute(1, 2, 0)[keep]
    return (rgb.clamp(0, 1) * 255).round().to(torch.uint8)


def fuse_view(
    index: int, views: Sequence[Any], pairs: Sequence[Sequence[int]], config: Optional[FusionConfig] = None
) -> PointCloud:
    """The fused points of reference view ``index`` (its filtered pixels, averaged and lifted).

    Args:
        index: the reference view.
        views: the :class:`FusionView` sequence (indexed for the reference and each source only).
        pairs: ``pairs[index]`` lists the source views to check.
        config: thresholds (``None``: the official defaults).

    Returns:
        The reference's :class:`PointCloud` (``N`` kept pixels, row-major order).
    """
    return _fuse_view(index, views, pairs, _config(config)).cloud


def _fuse_view(index: int, views: Sequence[Any], pairs: Sequence[Sequence[int]], config: FusionConfig) -> FusionResult:
    ref = check_view(views[index], f"views[{index}]")
    depth = ref.depth
    has_depth = valid_depth(depth)
    keep = has_depth & (ref.confidence.to(depth.device) > config.conf_threshold)
    confident = int(keep.sum())
    sources = list(pairs[index])[: config.max_sources]
    required = config.required_views(len(sources))
    fused = torch.where(keep, depth, torch.zeros_like(depth))
    if required > 0 and confident > 0:
        fused = _average(ref, keep, views, sources, required, config)
        keep = fused > 0
    points = depth_to_points(torch.where(keep, fused, torch.ones_like(fused))[None], *_cams(ref))[0][keep]
    normals = None
    if config.normals:
        normals = depth_normals(fused, keep, ref.intrinsics, ref.extrinsics)[keep].to(torch.float32)
    cloud = PointCloud(points.to(torch.float32), _colors(ref.image.to(depth.device), keep), normals)
    valid, kept = int(has_depth.sum()), int(keep.sum())
    counts = FilterCounts(depth.numel(), depth.numel() - valid, valid - confident, confident - kept, kept)
    return FusionResult(cloud, counts, (required,))


def _cams(view: FusionView) -> tuple[torch.Tensor, torch.Tensor]:
    dtype, device = view.depth.dtype, view.depth.device
    return tuple(m.to(device=device, dtype=torch.float64).to(dtype)[None] for m in (view.intrinsics, view.extrinsics))


def _average(
    ref: FusionView, keep: torch.Tensor, views: Sequence[Any], sources: list[int], required: int, config: FusionConfig
) -> torch.Tensor:
    """``(H, W)`` mean of the reference and consistent source depths where enough sources agree, else 0."""
    H, W = ref.depth.shape
    flat = keep.reshape(-1).nonzero()[:, 0]
    pixels = create_meshgrid(H, W, False, ref.depth.device, ref.depth.dtype).reshape(-1, 2)[flat]
    depth = ref.depth.reshape(-1)[flat]
    total, count = depth.clone(), torch.zeros_like(flat)
    for j in sources:
        src = check_view(views[j], f"views[{j}]")
        out = consistent_depths(
            pixels,
            depth,
            ref.intrinsics,
            ref.extrinsics,
            src.depth,
            src.intrinsics,
            src.extrinsics,
            config.pixel_threshold,
            config.depth_threshold,
        )
        total += out.depth
        count += out.mask
        del src, out
    enough = count >= required
    fused = torch.zeros(H * W, dtype=depth.dtype, device=depth.device)
    fused[flat] = torch.where(enough, total / (count + 1), torch.zeros_like(total))
    return fused.view(H, W)


def _wrap(progress: Optional[Progress], iterable: Any, **kwargs: Any) -> Any:
    return iterable if progress is None else progress(iterable, **kwargs)


def fuse_depth_maps(
    views: Sequence[FusionView],
    pairs: Sequence[Sequence[int]],
    config: Optional[FusionConfig] = None,
    progress: Optional[Progress] = None,
) -> PointCloud:
    """Filter and fuse per-view depth maps into one coloured point cloud (:func:`fuse_and_count`'s cloud).

    Args:
        views: ``V`` :class:`FusionView` items; may be lazy (``len`` + ``__getitem__``, e.g. loading
            from disk). Each view is indexed once as a reference and once per pair list it appears in.
        pairs: ``pairs[i]`` the source view indices of view ``i`` (e.g. from ``pair.txt``).
        config: :class:`FusionConfig` thresholds (``None``: ``FusionConfig()``, the official defaults).
        progress: optional ``progress(iterable, **tqdm_kwargs)`` wrapping the loop over reference views.

    Returns:
        :class:`PointCloud` of ``N`` points (``N = 0`` when everything is filtered), views in order.

    Convention:
        Depth is camera z (``0``/non-finite: none); ``K (3, 3)`` at the view's resolution with integer
        pixel centres; extrinsics world→camera ``(4, 4)``.

    Example:
        >>> from mvsblocks.synthetic import Plane, horizontal_rig, render_depth
        >>> K, E = horizontal_rig(4, 16, 20, focal=40.0, baseline=2.0)
        >>> depth, _ = render_depth([Plane((0, 0, 100.0), (0, 0, -1.0))], K, E, 16, 20)
        >>> views = [FusionView(d, torch.ones(16, 20), torch.rand(3, 16, 20), k.float(), e.float())
        ...          for d, k, e in zip(depth, K, E)]
        >>> pairs = [[j for j in range(4) if j != i] for i in range(4)]
        >>> cloud = fuse_depth_maps(views, pairs)
        >>> cloud.points.shape[1], bool((cloud.points[:, 2] - 100).abs().max() < 1e-3)
        (3, True)
    """
    return fuse_and_count(views, pairs, config, progress).cloud


def fuse_and_count(
    views: Sequence[FusionView],
    pairs: Sequence[Sequence[int]],
    config: Optional[FusionConfig] = None,
    progress: Optional[Progress] = None,
) -> FusionResult:
    """:func:`fuse_depth_maps`, with the pixels each filter removed (:class:`FilterCounts`, summed over views).

    Example:
        >>> from mvsblocks.synthetic import Plane, horizontal_rig, render_depth
        >>> K, E = horizontal_rig(2, 8, 8, focal=20.0, baseline=1.0)
        >>> depth, _ = render_depth([Plane((0, 0, 50.0), (0, 0, -1.0))], K, E, 8, 8)
        >>> confidence = torch.ones(8, 8); confidence[:2] = 0.0   # two rows not trusted
        >>> views = [FusionView(d, confidence, torch.rand(3, 8, 8), k.float(), e.float())
        ...          for d, k, e in zip(depth, K, E)]
        >>> fuse_and_count(views, [[1], [0]]).counts.low_confidence   # 2 views x 2 rows x 8 pixels
        32
    """
    config = _config(config)
    parts, counts, required = [], [], set()
    for result in fuse_views(views, pairs, config, progress=progress):
        parts.append(result.cloud)
        counts.append(result.counts)
        required.update(result.required_views)
    total = FilterCounts.total(counts)
    if not parts:
        return FusionResult(empty_cloud(config.normals), total)
    cloud = PointCloud(*(None if parts[0][k] is None else torch.cat([p[k] for p in parts]) for k in range(3)))
    return FusionResult(cloud, total, tuple(sorted(required)))


def fuse_views(
    views: Sequence[FusionView],
    pairs: Sequence[Sequence[int]],
    config: Optional[FusionConfig] = None,
    indices: Optional[Iterable[int]] = None,
    progress: Optional[Progress] = None,
) -> Iterator[FusionResult]:
    """Fuse the reference views ``indices`` one at a time, yielding each one's :class:`FusionResult` (on the CPU).

    The streaming form of :func:`fuse_and_count`: concatenating the yielded clouds of ``indices=range(V)`` in
    order gives its cloud, and summing the counts its counts. A caller can write each part out and drop it
    (memory flat in ``V``), or fuse a share of the references in each of several processes.

    Args:
        views, pairs, config: as for :func:`fuse_depth_maps` (``pairs`` is checked against all ``V`` views).
        indices: the reference views to fuse, in the order yielded (default ``range(V)``).
        progress: optional ``progress(iterable, **tqdm_kwargs)`` around the loop over ``indices``.

    Example:
        >>> from mvsblocks.synthetic import Plane, horizontal_rig, render_depth
        >>> K, E = horizontal_rig(3, 8, 8, focal=20.0, baseline=1.0)
        >>> depth, _ = render_depth([Plane((0, 0, 50.0), (0, 0, -1.0))], K, E, 8, 8)
        >>> views = [FusionView(d, torch.ones(8, 8), torch.rand(3, 8, 8), k.float(), e.float())
        ...          for d, k, e in zip(depth, K, E)]
        >>> pairs = [[1, 2], [0, 2], [0, 1]]
        >>> [part.cloud.points.shape[0] for part in fuse_views(views, pairs, indices=[2, 0])]
        [56, 56]
        >>> sum(part.counts.kept for part in fuse_views(views, pairs)) == len(fuse_depth_maps(views, pairs).points)
        True
    """
    config = _config(config)
    check_pairs(pairs, len(views))
    indices = range(len(views)) if indices is None else list(indices)
    bad = [i for i in indices if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < len(views)]
    if bad:
        raise ValueError(f"`indices` must be view indices in [0, {len(views)}), got {bad[:8]}")
    for index in _wrap(progress, indices, desc="fusion", unit="view"):
        part, view_counts, view_required = _fuse_view(index, views, pairs, config)
        logger.debug("view %d: %d fused points (%s)", index, part.points.shape[0], view_counts)
        yield FusionResult(PointCloud(*(None if t is None else t.cpu() for t in part)), view_counts, view_required)
