"""Structure from motion on a folder of photos, through ``pycolmap`` (the optional ``[sfm]`` extra).

:func:`run_sfm` is what ``mvsblocks reconstruct PHOTOS_DIR --out DIR`` runs when the input is a bare
folder of images: COLMAP's SIFT features (CPU), exhaustive matching and the incremental mapper, one
camera per image size (``CameraMode.AUTO``). The model is written to ``{work}/sparse/0`` (BINARY, as the
``colmap mapper`` CLI writes it), with the feature database beside it, so a rerun finds the model and
resumes, and the user can open it in COLMAP's GUI.

Convention:
    A two-view set cannot be initialised with COLMAP's default 16° initial triangulation angle when the
    photos are a narrow-baseline pair: the mapper then retries with :data:`INIT_ANGLES` (the angle of the
    ``colmap mapper --Mapper.init_min_tri_angle`` flag) until a model registers every photo or the
    list ends; the best model is kept and the angle used is logged and returned. On the two-photo
    synthetic scenes of :mod:`mvsblocks.apps.panel.sfm_check` (12-30° apart, 900-2500 features per photo,
    46-194 verified matches) pycolmap 4.2's mapper still finds no initial pair at any of these angles; the
    error then says what to do instead.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import os
import shutil
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, NamedTuple, Optional

__all__ = ["INIT_ANGLES", "PHOTO_SUFFIXES", "SfmResult", "find_photos", "import_pycolmap", "run_sfm"]

logger = logging.getLogger(__name__)

#: Initial triangulation angles (degrees) the mapper tries, COLMAP's default first.
INIT_ANGLES = (16.0, 4.0, 1.0)
#: The suffixes of the files :func:`find_photos` takes as photos (case-insensitive).
PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff", ".bmp")
#: Where the model goes inside the work folder (``sparse/0`` as ``colmap mapper`` writes it).
MODEL_DIR = Path("sparse") / "0"

Progress = Callable[..., Iterable]


class SfmResult(NamedTuple):
    """What :func:`run_sfm` produced.

    Attributes:
        model_dir: the sparse model folder (``cameras.bin``, ``images.bin``, ``points3D.bin``).
        num_photos: photos in the input folder.
        num_registered: photos the model registered.
        init_angle: the initial triangulation angle that produced the model (``None``: read back from a
            previous run).
        resumed: the model was found from a previous run.
    """

    model_dir: Path
    num_photos: int
    num_registered: int
    init_angle: Optional[float]
    resumed: bool


def import_pycolmap() -> Any:
    """``pycolmap``, or an ``ImportError`` that says how to install it."""
    try:
        return importlib.import_module("pycolmap")
    except ImportError as error:
        raise ImportError(
            "a folder of photos needs structure from motion, which runs through pycolmap: "
            "`pip install pycolmap` (or `pip install mvsblocks[sfm]`); or run COLMAP yourself and pass its "
            "workspace (see the guide 'Your photos -> point cloud')"
        ) from error


@contextlib.contextmanager
def _colmap_log_level(pycolmap: Any) -> Iterator[None]:
    """COLMAP's own log shows its warnings and errors only, unless this module logs at DEBUG (``-v``)."""
    before = pycolmap.logging.minloglevel
    pycolmap.logging.minloglevel = 0 if logger.isEnabledFor(logging.DEBUG) else 1
    try:
        yield
    finally:
        pycolmap.logging.minloglevel = before


def find_photos(folder: Path) -> list[str]:
    """The image file names directly in ``folder`` (sorted), by suffix (:data:`PHOTO_SUFFIXES`)."""
    return sorted(p.name for p in Path(folder).iterdir() if p.is_file() and p.suffix.lower() in PHOTO_SUFFIXES)


def _wrap(progress: Optional[Progress], iterable: Iterable, **kwargs: Any) -> Iterable:
    return iterable if progress is None else progress(iterable, **kwargs)


def _registered(pycolmap: Any, model_dir: Path) -> int:
    return pycolmap.Reconstruction(str(model_dir)).num_reg_images()


def _map(pycolmap: Any, database: Path, photos: Path, out: Path, angle: float) -> tuple[Any, int]:
    """The mapper's largest model with initial angle ``angle`` (``None`` if it built none) and its size."""
    options = pycolmap.IncrementalPipelineOptions()
    options.mapper.init_min_tri_angle = angle
    options.num_threads = max(1, len(os.sched_getaffinity(0)))
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    models = pycolmap.incremental_mapping(str(database), str(photos), str(out), options=options)
    if not models:
        return None, 0
    best = max(models.values(), key=lambda m: m.num_reg_images())
    return best, best.num_reg_images()


def _run_steps(pycolmap: Any, steps: list, names: list[str], photos: Path, database: Path, scratch: Path, progress):
    """Features, matching, then the mapper at each initial angle until every photo registers; the best model."""
    best, best_count, best_angle = None, 0, None
    for step, angle in _wrap(progress, steps, desc="structure from motion", unit="step"):
        if step == "features":
            extraction = pycolmap.FeatureExtractionOptions()
            extraction.num_threads = max(1, len(os.sched_getaffinity(0)))
            pycolmap.extract_features(
                str(database), str(photos), image_names=names, extraction_options=extraction, device=pycolmap.Device.cpu
            )
        elif step == "matching":
            pycolmap.match_exhaustive(str(database), device=pycolmap.Device.cpu)
        elif best_count < len(names):
            model, count = _map(pycolmap, database, photos, scratch, angle)
            logger.info("mapper with init_min_tri_angle %g: %d of %d photos registered", angle, count, len(names))
            if count > best_count:
                best, best_count, best_angle = model, count, angle
    return best, best_count, best_angle


def run_sfm(photos: Path, work: Path, progress: Optional[Progress] = None) -> SfmResult:
    """Run SIFT, exhaustive matching and the incremental mapper on ``photos``; the model goes in ``work``.

    Args:
        photos: a folder of at least two photos (see :func:`find_photos`).
        work: the folder that receives ``database.db`` and ``sparse/0`` (created if missing); a model
            already in ``work/sparse/0`` is reused (delete ``work`` to run SfM again).
        progress: optional ``progress(iterable, **tqdm_kwargs)`` around the steps.

    Returns:
        :class:`SfmResult`.

    Raises:
        ImportError: pycolmap is missing (the message says how to install it).
        ValueError: fewer than two photos, or no model registers two photos (naming the folder).

    Example:
        >>> run_sfm(Path("my_photos"), Path("out/sfm"))  # doctest: +SKIP
        SfmResult(model_dir=PosixPath('out/sfm/sparse/0'), num_photos=12, num_registered=12, ...)
    """
    names = find_photos(photos)
    if len(names) < 2:
        raise ValueError(f"{photos} holds {len(names)} photo(s) ({', '.join(PHOTO_SUFFIXES)}); SfM needs at least 2")
    pycolmap = import_pycolmap()
    model_dir = Path(work) / MODEL_DIR
    if (model_dir / "images.bin").is_file():
        logger.info("reusing the SfM model in %s", model_dir)
        return SfmResult(model_dir, len(names), _registered(pycolmap, model_dir), None, True)
    Path(work).mkdir(parents=True, exist_ok=True)
    database = Path(work) / "database.db"
    if database.exists():
        database.unlink()  # an interrupted run's partial database
    steps = [("features", None), ("matching", None)] + [("mapping", angle) for angle in INIT_ANGLES]
    scratch = Path(work) / "mapper"
    with _colmap_log_level(pycolmap):
        best, best_count, best_angle = _run_steps(pycolmap, steps, names, photos, database, scratch, progress)
    if best is None or best_count < 2:
        raise ValueError(
            f"structure from motion found no model in {photos}: the photos share too few matching features "
            "(take them with more overlap and texture). A set of two photos often cannot be initialised even at "
            f"{INIT_ANGLES[-1]:g} degrees: add photos, or give the cameras (a COLMAP model with known poses, or "
            "an evaluation-layout scan) and run reconstruct on that"
        )
    staging = model_dir.with_name(".0.partial")
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    best.write_binary(str(staging))
    staging.replace(model_dir)
    shutil.rmtree(scratch, ignore_errors=True)
    logger.info("SfM model: %d of %d photos registered, written to %s", best_count, len(names), model_dir)
    return SfmResult(model_dir, len(names), best_count, best_angle, False)
