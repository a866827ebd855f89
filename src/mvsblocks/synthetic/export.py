"""Export analytic synthetic scenes in the CasMVSNet evaluation layout, so every tool runs on them.

It imports the synthetic modules it needs directly (not the :mod:`mvsblocks.synthetic` package,
which imports this module) and the layout writer from :mod:`mvsblocks.io.layout`, which never
imports the synthetic package, so the import graph stays free of cycles.

With ``image_format="jpg"`` the output is what the official CasMVSNet/DDR-Net ``general_eval.py``
loader reads unchanged: ``{scan}/images/{view:08d}.jpg``, ``{scan}/cams/{view:08d}_cam.txt`` (the
extrinsic on lines 1-4, the intrinsic at the image resolution on lines 7-9, and on line 11
``depth_min depth_interval depth_num depth_max``) and ``{scan}/pair.txt``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Optional, Union

from mvsblocks.io.layout import SCAN_ENTRIES, write_eval_layout
from mvsblocks.synthetic.dataset import item_seed
from mvsblocks.synthetic.render import render_depth
from mvsblocks.synthetic.sample import make_sample
from mvsblocks.synthetic.scene import Difficulty

__all__ = ["IMAGE_FORMATS", "SIZE_MULTIPLE", "write_synthetic_scenes"]

#: ``image_format`` values and the suffix each writes.
IMAGE_FORMATS = {"png": ".png", "jpg": ".jpg"}
#: ``height`` and ``width`` must be multiples of this (the 3-stage networks downsample by 4 and their
#: 3D U-Nets by 8 more).
SIZE_MULTIPLE = 32


def _check_int(value, name: str, low: int, hint: str = "") -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"`{name}` must be an integer >= {low}{hint}, got {value!r}")


def _check_arguments(num_scenes, seed, num_views, height, width, num_depth, image_format) -> None:
    """Refuse, before anything is written, what the network (or the layout) cannot take."""
    _check_int(num_scenes, "num_scenes", 1)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ValueError(f"`seed` must be an integer, got {seed!r}")
    _check_int(num_views, "num_views", 2, " (a reference and at least one source view)")
    _check_int(num_depth, "num_depth", 2, " (a sweep needs two planes)")
    for name, size in (("height", height), ("width", width)):
        _check_int(size, name, SIZE_MULTIPLE)
        if size % SIZE_MULTIPLE:
            lower = size // SIZE_MULTIPLE * SIZE_MULTIPLE
            raise ValueError(
                f"`{name}` must be a multiple of {SIZE_MULTIPLE} (the network downsamples by {SIZE_MULTIPLE}), "
                f"got {size}; use {lower} or {lower + SIZE_MULTIPLE}"
            )
    if image_format not in IMAGE_FORMATS:
        raise ValueError(f"`image_format` must be one of {sorted(IMAGE_FORMATS)}, got {image_format!r}")


def write_synthetic_scenes(
    root: Union[str, os.PathLike],
    num_scenes: int = 1,
    *,
    seed: int = 0,
    num_views: int = 5,
    height: int = 256,
    width: int = 320,
    num_depth: int = 192,
    difficulty: Optional[Difficulty] = None,
    overwrite: bool = False,
    progress: Optional[Callable[..., Iterable]] = None,
    image_format: str = "png",
) -> list[Path]:
    """Render ``num_scenes`` random scenes and write them as ``root/scan{i}/{images,cams,depths,masks,pair.txt}``.

    Every view gets its exact ground-truth depth and mask, and the same sweep (``depth_values`` of the
    reference view) as its depth range, written as ``depth_min depth_interval depth_num depth_max``.
    Scene ``i`` is the same as item ``i`` of :class:`mvsblocks.synthetic.SyntheticMVSDataset` with
    the same seed and sizes; :class:`~mvsblocks.data.MVSDataset` reads it back with its defaults
    (``num_depth`` and ``interval_scale=1.0`` from the cams).

    Each scene is written under a temporary hidden name and renamed into place when complete, so an
    interrupted or failing run (also with ``overwrite=True``) never leaves a half-written scene or
    loses the old one.

    Args:
        root: output folder (created if missing).
        num_scenes: how many scenes.
        seed: dataset seed.
        num_views: views per scene, at least 2.
        height: image height, a positive multiple of 32.
        width: image width, a positive multiple of 32.
        num_depth: planes of the sweep, at least 2.
        difficulty: scene difficulty knobs.
        overwrite: replace existing scene folders; without it an existing scan raises ``FileExistsError``
            before anything is written.
        progress: an optional ``tqdm``-like wrapper for the loop.
        image_format: ``"png"`` (lossless, default) or ``"jpg"`` (what the official CasMVSNet/DDR-Net
            ``general_eval.py`` loader reads).

    Returns:
        The scene folders written.

    Raises:
        ValueError: an argument the network or the layout cannot take, with the value to use instead.
        FileExistsError: a scene exists and ``overwrite`` is False.

    Example:
        >>> import tempfile
        >>> [p.name for p in write_synthetic_scenes(tempfile.mkdtemp(), 2, num_views=2, height=32, width=32,
        ...                                         num_depth=8, image_format="jpg")]
        ['scan1', 'scan2']
    """
    _check_arguments(num_scenes, seed, num_views, height, width, num_depth, image_format)
    scans = [f"scan{index + 1}" for index in range(num_scenes)]
    if not overwrite:
        for scan in scans:
            existing = [Path(root) / scan / name for name in SCAN_ENTRIES if (Path(root) / scan / name).exists()]
            if existing:
                raise FileExistsError(f"{existing[0]} already exists; pass overwrite=True to replace the scene {scan}")
    indices: Iterable[int] = range(num_scenes)
    if progress is not None:
        indices = progress(indices, desc="scenes", unit="scene")
    return [
        _write_scene(root, scans[index], item_seed(seed, index), num_views, height, width, num_depth, difficulty,
                     overwrite, IMAGE_FORMATS[image_format])
        for index in indices
    ]  # fmt: skip


def _write_scene(root, scan, seed, num_views, height, width, num_depth, difficulty, overwrite, suffix) -> Path:
    sample = make_sample(
        seed,
        num_views=num_views,
        height=height,
        width=width,
        num_depth=num_depth,
        difficulty=difficulty,
        with_points=False,
    )
    depth, mask = render_depth(sample.scene, sample.intrinsics, sample.extrinsics, height, width)
    values = sample.depth_values
    interval = float(values[1] - values[0])
    return write_eval_layout(
        root,
        scan,
        sample.images,
        sample.intrinsics,
        sample.extrinsics,
        [float(values[0])] * num_views,
        [interval] * num_views,
        num_depth,
        depths=depth,
        masks=mask,
        overwrite=overwrite,
        depth_max=[float(values[-1])] * num_views,
        image_ext=suffix,
    )
