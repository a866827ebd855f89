"""From calibrated images to depth maps and a fused point cloud: :func:`reconstruct`."""

from __future__ import annotations

import functools
import logging
import shutil
import tempfile
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, NamedTuple, Optional, Union

from mvsblocks.apps.estimators import DepthEstimator
from mvsblocks.apps.reconstruct.colmap_input import convert_colmap
from mvsblocks.apps.reconstruct.config import NETWORK, ReconstructConfig, ReconstructResult
from mvsblocks.apps.reconstruct.depth_range import SparseEvidence
from mvsblocks.apps.reconstruct.depth_stage import run_depth_stage
from mvsblocks.apps.reconstruct.estimators import depth_estimator, estimate_view
from mvsblocks.apps.reconstruct.fingerprint import fingerprint, input_files
from mvsblocks.apps.reconstruct.fused_views import DiskViews, fusion_pairs
from mvsblocks.apps.reconstruct.lock import lock_folder
from mvsblocks.apps.reconstruct.out_dir import OutputPaths, check_out_dir, open_out_dir, write_report
from mvsblocks.apps.reconstruct.range_pass import choose_ranges
from mvsblocks.apps.reconstruct.sfm import run_sfm
from mvsblocks.apps.reconstruct.sources import COLMAP, PHOTOS, SceneInput, detect_input
from mvsblocks.apps.reconstruct.views import SceneViews
from mvsblocks.apps.weights import resolve_device
from mvsblocks.fusion import FilterCounts, fuse_and_count
from mvsblocks.io import atomic_file, read_ply, write_pair, write_ply
from mvsblocks.settings import to_plain

__all__ = ["MIN_SOURCES", "reconstruct"]

logger = logging.getLogger(__name__)

#: Source views kept per reference in the ``pair.txt`` of a converted COLMAP model (fusion checks them).
MIN_SOURCES = 10
#: Options that do not change what is written (a rerun with other values resumes).
_RUN_LOCAL = ("force", "device")
#: The plane sweep's options (left out of a network run's manifest, so that runs made before they existed resume).
_SWEEP = ("method", "sweep_cost", "sweep_window", "sweep_aggregation", "sweep_radius", "sweep_eps", "sweep_subpixel")

Progress = Callable[..., Iterable]


def _manifest(source: SceneInput, config: ReconstructConfig) -> dict[str, Any]:
    unused = _SWEEP if config.method == NETWORK else ("checkpoint",)
    options = {k: v for k, v in to_plain(config).items() if k not in _RUN_LOCAL + unused}
    images = None if source.images is None else str(source.images.resolve())
    return {"format": 1, "input": str(source.path.resolve()), "kind": source.kind, "images": images, "options": options}


class _Scene(NamedTuple):
    """The evaluation-layout scene a run reads, and what the sparse points say per view (COLMAP only)."""

    path: Path
    evidence: Optional[Mapping[int, SparseEvidence]]


def _scene(source: SceneInput, config: ReconstructConfig, stack: ExitStack) -> _Scene:
    if source.kind != COLMAP:
        return _Scene(source.path, None)
    work = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="mvsblocks-reconstruct-")))
    num_src = max(MIN_SOURCES, config.num_views - 1)
    return _Scene(*convert_colmap(source.path, source.images, work, num_src, config.num_depth))


def _views(scene: _Scene, config: ReconstructConfig, estimator: DepthEstimator) -> SceneViews:
    return SceneViews(scene.path, config.max_size, estimator.size_multiple, estimator.stage_scales,
                      config.num_depth, cache_size=2 * config.num_views + 2)  # fmt: skip


def _check_sources(source: SceneInput, scene_dir: Path, views: SceneViews) -> None:
    """Refuse a scene in which no view has a source view (nothing could be reconstructed)."""
    if any(pair.src_views for pair in views.pairs):
        return
    where = scene_dir / "pair.txt" if source.kind != COLMAP else f"the COLMAP model in {source.path}"
    raise ValueError(f"{where}: no view has a source view, so no depth map can be made")


def _weights_file(config: ReconstructConfig) -> list[Path]:
    """The checkpoint file a network run reads (none for the shipped weights, ``checkpoint=None``)."""
    return [Path(config.checkpoint)] if config.method == NETWORK and config.checkpoint is not None else []


def _copy_once(source: Path, target: Path) -> None:
    if source.is_file() and not target.exists():
        with atomic_file(target, overwrite=False) as temporary:
            shutil.copyfile(source, temporary)


def reconstruct(
    input_path: Union[str, Path],
    out_dir: Union[str, Path],
    config: Optional[ReconstructConfig] = None,
    progress: Optional[Progress] = None,
) -> ReconstructResult:
    """Estimate a depth map per view of ``input_path`` and fuse them into ``out_dir/fused.ply``.

    Depth comes from DDRNet (``config.method="network"``) or from the classical plane sweep with no
    learned weights (``"plane-sweep"``, :func:`mvsblocks.baselines.classical_plane_sweep`), see
    :mod:`mvsblocks.apps.reconstruct.estimators`.

    Args:
        input_path: an evaluation-layout scan, a COLMAP workspace or a sparse model folder (with
            ``config.images``); see :mod:`mvsblocks.apps.reconstruct.sources`.
        out_dir: the output folder (layout in :mod:`mvsblocks.apps.reconstruct.out_dir`).
        config: the options (default ``ReconstructConfig()``).
        progress: optional ``progress(iterable, **tqdm_kwargs)`` (e.g. ``tqdm.tqdm``) around the loops
            over views (depth maps, then fusion).

    Returns:
        :class:`ReconstructResult`.

    The run holds the lock of ``out_dir`` (:mod:`mvsblocks.apps.reconstruct.lock`) from before it reads the
    scene until it ends. A rerun with the same input files (compared by content, see
    :mod:`mvsblocks.apps.reconstruct.fingerprint`) and options resumes: views whose files exist are skipped
    (every file is written atomically, so an interrupted run, Ctrl-C included, leaves only complete
    files). With ``config.force`` over earlier outputs, the new run is staged inside ``out_dir`` and
    replaces them only once it succeeds (:mod:`mvsblocks.apps.reconstruct.out_dir`). A COLMAP model is
    converted in a temporary folder: distorted images are undistorted, depth ranges come from the
    sparse points and source views from MVSNet's score (:func:`~mvsblocks.io.import_colmap`).

    Raises:
        FileNotFoundError: the input, an image, a model file or the checkpoint is missing (naming it).
        DataFormatError: (a ``ValueError``) a malformed input file, naming it.
        ValueError: an unrecognised input, an empty COLMAP model or one without points, an output
            folder that holds the input, a scene in which no view has a source view.
        FileExistsError: ``out_dir`` holds another run's outputs, or outputs made from inputs that have
            changed since, and ``config.force`` is False; or another run holds its lock
            (:class:`~mvsblocks.apps.reconstruct.lock.FolderLockedError`, naming its pid, host and lock file).
        NotARegularFileError: an output to replace is a FIFO, a device node or a socket
            (:mod:`mvsblocks.io.atomic`).

    Example:
        >>> from mvsblocks.synthetic import write_synthetic_scenes
        >>> import tempfile
        >>> root = tempfile.mkdtemp()
        >>> scan = write_synthetic_scenes(root, 1, num_views=3, height=64, width=64, num_depth=32)[0]
        >>> result = reconstruct(scan, f"{root}/out", ReconstructConfig(num_views=3))
        >>> len(result.depth_paths), result.ply.name
        (3, 'fused.ply')
    """
    config = ReconstructConfig() if config is None else config
    if not isinstance(config, ReconstructConfig):
        raise TypeError(f"`config` must be a ReconstructConfig, got {type(config).__name__}")
    out_dir = Path(out_dir)
    source = detect_input(input_path, config.images, config.model)
    estimator = depth_estimator(config, resolve_device(config.device))
    check_out_dir(out_dir, source.path)
    with ExitStack() as stack:
        stack.enter_context(lock_folder(out_dir))
        if source.kind == PHOTOS:  # the inputs are the photos; SfM writes its model into the output folder
            target, resumed = _open(stack, out_dir, source, input_files(source, [], config.num_views), config)
            sfm = run_sfm(source.path, target / "sfm", progress)
            source = SceneInput(COLMAP, sfm.model_dir, source.images)
            scene = _scene(source, config, stack)
            views = _views(scene, config, estimator)
            _check_sources(source, scene.path, views)
        else:
            scene = _scene(source, config, stack)
            views = _views(scene, config, estimator)
            _check_sources(source, scene.path, views)
            files = input_files(source, views.pairs, config.num_views)
            target, resumed = _open(stack, out_dir, source, files, config)
        ranges = choose_ranges(scene.path, scene.evidence, config, estimator, target, progress)
        views.ranges = {view: (r.lo, r.hi) for view, r in ranges.items() if r.how != "cams"}
        report = _depth_and_fusion(views, scene.path, target, estimator, config, resumed, progress)
        write_report(target, {**report, "ranges": {str(v): r.to_json() for v, r in sorted(ranges.items())}})
    logger.info("%s: %d depth maps, %d fused points", out_dir, len(report["views"]), report["points"])
    depth_paths = [OutputPaths.of(out_dir, view).depth for view in report["views"]]
    return ReconstructResult(out_dir, depth_paths, out_dir / "fused.ply", report["points"], report["skipped"])


def _open(stack: ExitStack, out_dir: Path, source: SceneInput, files: list[Path], config: ReconstructConfig):
    """``(target, resumed)``: where the run writes (``out_dir``, or a ``--force`` run's staging folder)."""
    inputs = fingerprint(files + _weights_file(config))
    return stack.enter_context(open_out_dir(out_dir, _manifest(source, config), inputs, config.force))


def _depth_and_fusion(
    views: SceneViews,
    scene_dir: Path,
    target: Path,
    estimator: DepthEstimator,
    config: ReconstructConfig,
    resumed: bool,
    progress: Optional[Progress],
) -> dict[str, Any]:
    """Write the depth maps and the fused cloud into ``target``; return the run's report."""
    if not (target / "pair.txt").exists():
        write_pair(target / "pair.txt", views.pairs)
    _copy_once(scene_dir / "image_names.txt", target / "image_names.txt")
    start = time.perf_counter()
    estimate = functools.partial(estimate_view, estimator)
    stage = run_depth_stage(estimate, views, target, config.num_views, progress)
    seconds = time.perf_counter() - start
    new = len(stage.done) - stage.skipped
    if new:
        logger.info("depth maps: %.2f s per view (%d views)", seconds / new, new)
    ply = target / "fused.ply"
    report: dict[str, Any] = {"views": stage.done, "skipped": stage.skipped,
                              "depth_seconds_per_view": seconds / new if new else None}  # fmt: skip
    if resumed and stage.skipped == len(stage.done) and ply.is_file():
        return {**report, "points": len(read_ply(ply).points), "fusion": None}
    pairs = fusion_pairs(views.pairs, stage.done)
    fused = fuse_and_count(DiskViews(target, stage.done), pairs, config.fusion, progress)
    write_ply(ply, fused.cloud, overwrite=True)
    required = list(fused.required_views)
    logger.info("fusion: %s; consistent source views required: %s", _counts_text(fused.counts), required)
    if not fused.cloud.points.shape[0]:
        _warn_empty(ply, fused.counts)
    fusion = {"counts": fused.counts._asdict(), "required_views": required}
    return {**report, "points": int(fused.cloud.points.shape[0]), "fusion": fusion}


def _counts_text(counts: FilterCounts) -> str:
    return (f"{counts.kept} of {counts.pixels} pixels kept ({counts.no_depth} without depth, {counts.low_confidence} "
            f"below the confidence threshold, {counts.inconsistent} without enough consistent views)")  # fmt: skip


def _warn_empty(ply: Path, counts: FilterCounts) -> None:
    field, flag = counts.largest_filter()
    logger.warning("%s holds no point: %s; the %s filter removed the most, loosen %s", ply.name,
                   _counts_text(counts), field.replace("_", " "), flag)  # fmt: skip
