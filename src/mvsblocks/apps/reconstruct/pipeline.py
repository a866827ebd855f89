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
from mvsblocks.apps.reconstruct.fused_cloud import CloudPart, fuse_share, join_parts
from mvsblocks.apps.reconstruct.fused_views import DiskViews, fusion_pairs
from mvsblocks.apps.reconstruct.lock import lock_folder
from mvsblocks.apps.reconstruct.out_dir import OutputPaths, check_out_dir, open_out_dir, write_report
from mvsblocks.apps.reconstruct.range_pass import choose_ranges, probe_ranges, views_to_probe
from mvsblocks.apps.reconstruct.sfm import run_sfm
from mvsblocks.apps.reconstruct.sharding import Ranks, balanced_shares, open_ranks
from mvsblocks.apps.reconstruct.sources import COLMAP, PHOTOS, SceneInput, detect_input
from mvsblocks.apps.reconstruct.views import SceneViews
from mvsblocks.fusion import FilterCounts
from mvsblocks.io import atomic_file, read_ply, write_pair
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
            over views (depth maps, then fusion); under torchrun, on rank 0 only (around its share).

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

    Under ``torchrun`` (``RANK``/``WORLD_SIZE`` set; :mod:`mvsblocks.apps.reconstruct.sharding`) the ranks share
    the work and write the same files as one process, byte for byte: rank 0 holds the lock, writes the manifest,
    ``ranges.json`` and ``pair.txt``; each rank probes its share of the open views for the range pass, writes
    the depth maps of its share of the missing views (balanced by pixels and views read; on CUDA each rank
    uses ``cuda:LOCAL_RANK``) and fuses its share of the reference views into a part file, which rank 0 joins
    into ``fused.ply``. Every rank returns the same result. A rerun
    with any number of ranks resumes, a killed rank's views included.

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
        RankFailedError: (a ``RuntimeError``, under torchrun) another rank failed; the rank that failed
            raises its own error (:mod:`mvsblocks.apps.reconstruct.sharding`).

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
    check_out_dir(out_dir, source.path)
    with open_ranks(config.device) as ranks, ExitStack() as stack:
        estimator = depth_estimator(config, ranks.device)
        run = _Run(ranks, stack, out_dir, source, config, estimator, progress if ranks.is_main else None)
        opened = ranks.main_only(run.open)
        ranks.each(lambda: run.read_scene(opened))
        probing = ranks.main_only(run.plan_probes)
        probes = ranks.each(lambda: run.probe(probing))
        plan = ranks.main_only(lambda: run.plan(probes))
        stage = ranks.each(lambda: run.depth(plan))
        fusion = ranks.main_only(lambda: run.plan_fusion(plan, stage))
        parts = ranks.each(lambda: run.fuse(fusion))
        report = ranks.main_only(lambda: run.finish(plan, stage, fusion, parts))
        ranks.main_only(stack.close)  # rank 0 releases the lock (a --force run's outputs are swapped in first)
    if ranks.is_main:
        logger.info("%s: %d depth maps, %d fused points", out_dir, len(report["views"]), report["points"])
    depth_paths = [OutputPaths.of(out_dir, view).depth for view in report["views"]]
    return ReconstructResult(out_dir, depth_paths, out_dir / "fused.ply", report["points"], report["skipped"])


class _Opened(NamedTuple):
    """What rank 0 tells the other ranks once it holds the folder: where to write, and what to read."""

    target: Path
    resumed: bool
    source: SceneInput


class _Plan(NamedTuple):
    """The depth stage's plan: the sweeps, the views done before, each rank's share of the others."""

    ranges: dict[int, tuple[float, float]]
    complete: list[int]
    shares: list[list[int]]


class _FusionPlan(NamedTuple):
    """Fusion's plan: the views with depth maps, whether the cloud is already there, each rank's references."""

    done: list[int]
    reuse: bool
    shares: list[list[int]]


class _Run:
    """The steps of one reconstruction; :func:`reconstruct` runs each on rank 0 or on every rank.

    In one process every step runs here in turn; under torchrun see :mod:`mvsblocks.apps.reconstruct.sharding`.
    """

    def __init__(self, ranks: Ranks, stack: ExitStack, out_dir: Path, source: SceneInput, config: ReconstructConfig,
                 estimator: DepthEstimator, progress: Optional[Progress]) -> None:  # fmt: skip
        self.ranks, self.stack, self.out_dir, self.source = ranks, stack, out_dir, source
        self.config, self.estimator, self.progress = config, estimator, progress
        self.scene: Optional[_Scene] = None
        self.views: Optional[SceneViews] = None
        self.target, self.resumed, self.ranges = out_dir, False, {}
        self.sizes: dict[int, tuple[int, int]] = {}

    def open(self) -> _Opened:
        """Rank 0: lock ``out_dir``, read the scene (SfM first for photos), open the folder (manifest)."""
        config, source, stack = self.config, self.source, self.stack
        stack.enter_context(lock_folder(self.out_dir))
        if source.kind == PHOTOS:  # the inputs are the photos; SfM writes its model into the output folder
            target, resumed = _open(stack, self.out_dir, source, input_files(source, [], config.num_views), config)
            sfm = run_sfm(source.path, target / "sfm", self.progress)
            source = SceneInput(COLMAP, sfm.model_dir, source.images)
            self._read(source)
        else:
            self._read(source)
            files = input_files(source, self.views.pairs, config.num_views)
            target, resumed = _open(stack, self.out_dir, source, files, config)
        self.target, self.resumed = target, resumed
        return _Opened(target, resumed, source)

    def _read(self, source: SceneInput) -> None:
        self.scene = _scene(source, self.config, self.stack)
        self.views = _views(self.scene, self.config, self.estimator)
        _check_sources(source, self.scene.path, self.views)

    def read_scene(self, opened: _Opened) -> None:
        """Every rank: the scene rank 0 opened (the other ranks convert a COLMAP model themselves)."""
        self.target, self.resumed = opened.target, opened.resumed
        if self.scene is None:
            self._read(opened.source)

    def plan_probes(self) -> list[list[int]]:
        """Rank 0: each rank's share of the views the range pass probes (none when ``ranges.json`` is reused)."""
        scene = self.scene
        wanted = views_to_probe(scene.path, scene.evidence, self.config, self.estimator, self.target)
        return [[wanted[i] for i in share] for share in balanced_shares([1] * len(wanted), self.ranks.world_size)]

    def probe(self, probing: list[list[int]]) -> dict[int, Optional[tuple[float, float]]]:
        """Every rank: the low-resolution probes of its share of the open views (:func:`probe_ranges`)."""
        mine = probing[self.ranks.rank]
        if not mine:
            return {}
        return probe_ranges(self.scene.path, self.scene.evidence, self.config, self.estimator, mine, self.progress)

    def plan(self, probes: list[dict[int, Optional[tuple[float, float]]]]) -> _Plan:
        """Rank 0: the range pass (``ranges.json``), ``pair.txt``, and each rank's share of the missing views."""
        views, target, config = self.views, self.target, self.config
        made = {view: extent for share in probes for view, extent in share.items()}
        self.ranges = choose_ranges(self.scene.path, self.scene.evidence, config, self.estimator, target,
                                    self.progress, made)  # fmt: skip
        sweeps = {view: (r.lo, r.hi) for view, r in self.ranges.items() if r.how != "cams"}
        if not (target / "pair.txt").exists():
            write_pair(target / "pair.txt", views.pairs)
        _copy_once(self.scene.path / "image_names.txt", target / "image_names.txt")
        complete = [pair.ref_view for pair in views.pairs if OutputPaths.of(target, pair.ref_view).complete()]
        missing = [pair for pair in views.pairs if pair.ref_view not in set(complete)]
        batch = [min(len(pair.src_views), config.num_views - 1) for pair in missing]  # source views read
        costs = [self._pixels(pair.ref_view) * (1 + n) if n else 0 for pair, n in zip(missing, batch)]
        shares = [[missing[i].ref_view for i in share] for share in balanced_shares(costs, self.ranks.world_size)]
        return _Plan(sweeps, complete, shares)

    def _pixels(self, view: int) -> int:
        if view not in self.sizes:
            self.sizes[view] = self.views.fitted_size(view)
        height, width = self.sizes[view]
        return height * width

    def depth(self, plan: _Plan) -> tuple[list[int], float]:
        """Every rank: the depth maps of its share; ``(views written, seconds)``."""
        self.views.ranges = dict(plan.ranges)
        by_view = {pair.ref_view: pair for pair in self.views.pairs}
        share = [by_view[view] for view in plan.shares[self.ranks.rank]]
        if self.ranks.world_size > 1:
            missing = sum(len(views) for views in plan.shares)
            logger.info("rank %d of %d: %d of the %d missing depth maps", self.ranks.rank, self.ranks.world_size,
                        len(share), missing)  # fmt: skip
        start = time.perf_counter()
        estimate = functools.partial(estimate_view, self.estimator)
        stage = run_depth_stage(estimate, self.views, self.target, self.config.num_views, self.progress, share)
        return stage.done, time.perf_counter() - start

    def plan_fusion(self, plan: _Plan, stage: list[tuple[list[int], float]]) -> _FusionPlan:
        """Rank 0: the views with depth maps (``pair.txt`` order) and each rank's share of the references."""
        written = set(plan.complete).union(*(set(done) for done, _ in stage))
        done = [view for view in self.views.view_ids if view in written]
        new = sum(len(views) for views, _ in stage)
        if new:
            logger.info("depth maps: %.2f s per view (%d views)", sum(s for _, s in stage) / new, new)
        reuse = self.resumed_all(plan, done)
        pairs = fusion_pairs(self.views.pairs, done)
        sources = self.config.fusion.max_sources
        costs = [self._pixels(view) * (1 + len(pairs[i][:sources])) for i, view in enumerate(done)]
        shares = [list(share) for share in balanced_shares([] if reuse else costs, self.ranks.world_size)]
        return _FusionPlan(done, reuse, shares)

    def resumed_all(self, plan: _Plan, done: list[int]) -> bool:
        """Whether every depth map and the cloud are an earlier run's (fusion is then skipped)."""
        return self.resumed and len(plan.complete) == len(done) and (self.target / "fused.ply").is_file()

    def fuse(self, fusion: _FusionPlan) -> Optional[CloudPart]:
        """Every rank: fuse its share of the references into a part file (none when the cloud is reused)."""
        if fusion.reuse:
            return None
        pairs = fusion_pairs(self.views.pairs, fusion.done)
        views = DiskViews(self.target, fusion.done)
        share = fusion.shares[self.ranks.rank]
        return fuse_share(views, pairs, self.config.fusion, share, self.target, self.ranks.rank, self.progress)

    def finish(self, plan: _Plan, stage, fusion: _FusionPlan, parts: list[Optional[CloudPart]]) -> dict[str, Any]:
        """Rank 0: join the parts into ``fused.ply``, write the report into the manifest; return the report."""
        new = sum(len(views) for views, _ in stage)
        seconds = sum(s for _, s in stage)
        report: dict[str, Any] = {"views": fusion.done, "skipped": len(plan.complete),
                                  "depth_seconds_per_view": seconds / new if new else None}  # fmt: skip
        ply = self.target / "fused.ply"
        if fusion.reuse:
            report.update(points=len(read_ply(ply).points), fusion=None)
        else:
            points = join_parts(parts, ply, self.config.fusion.normals)
            counts = FilterCounts.total([part.counts for part in parts])
            required = sorted(set().union(*(part.required for part in parts)))
            logger.info("fusion: %s; consistent source views required: %s", _counts_text(counts), required)
            if not points:
                _warn_empty(ply, counts)
            report.update(points=points, fusion={"counts": counts._asdict(), "required_views": required})
        ranges = {str(v): r.to_json() for v, r in sorted(self.ranges.items())}
        write_report(self.target, {**report, "ranges": ranges})
        return report


def _open(stack: ExitStack, out_dir: Path, source: SceneInput, files: list[Path], config: ReconstructConfig):
    """``(target, resumed)``: where the run writes (``out_dir``, or a ``--force`` run's staging folder)."""
    inputs = fingerprint(files + _weights_file(config))
    return stack.enter_context(open_out_dir(out_dir, _manifest(source, config), inputs, config.force))


def _counts_text(counts: FilterCounts) -> str:
    return (f"{counts.kept} of {counts.pixels} pixels kept ({counts.no_depth} without depth, {counts.low_confidence} "
            f"below the confidence threshold, {counts.inconsistent} without enough consistent views)")  # fmt: skip


def _warn_empty(ply: Path, counts: FilterCounts) -> None:
    field, flag = counts.largest_filter()
    logger.warning("%s holds no point: %s; the %s filter removed the most, loosen %s", ply.name,
                   _counts_text(counts), field.replace("_", " "), flag)  # fmt: skip
