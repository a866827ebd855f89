"""Export analytic synthetic scenes in the CasMVSNet evaluation layout, so every tool runs on them.

It imports the synthetic modules it needs directly (not the :mod:`mvsblocks.data.synthetic` package,
which imports this module) and the layout writer from :mod:`mvsblocks.data.io.layout`, which never
imports the synthetic package, so the import graph stays free of cycles.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Optional, Union

from mvsblocks._checks import check_positive_int
from mvsblocks.data.io.layout import write_eval_layout
from mvsblocks.data.synthetic.dataset import item_seed
from mvsblocks.data.synthetic.render import render_depth
from mvsblocks.data.synthetic.sample import make_sample
from mvsblocks.data.synthetic.scene import Difficulty

__all__ = ["write_synthetic_scenes"]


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
) -> list[Path]:
    """Render ``num_scenes`` random scenes and write them as ``root/scan{i}/{images,cams,depths,masks,pair.txt}``.

    Every view gets its exact ground-truth depth and mask, and the same sweep (``depth_values`` of the
    reference view) as its depth range. Scene ``i`` is the same as item ``i`` of
    :class:`mvsblocks.data.synthetic.SyntheticMVSDataset` with the same seed and sizes.

    Args:
        root: output folder (created if missing).
        num_scenes: how many scenes.
        seed: dataset seed.
        num_views, height, width, num_depth: rig and sweep sizes (``height``, ``width``: multiples of 32).
        difficulty: scene difficulty knobs.
        overwrite: replace existing scene folders; without it an existing scan raises ``FileExistsError``.
        progress: an optional ``tqdm``-like wrapper for the loop.

    Returns:
        The scene folders written.
    """
    check_positive_int(num_scenes, "num_scenes")
    indices: Iterable[int] = range(num_scenes)
    if progress is not None:
        indices = progress(indices, desc="scenes", unit="scene")
    written = []
    for index in indices:
        sample = make_sample(
            item_seed(seed, index),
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
        written.append(
            write_eval_layout(
                root,
                f"scan{index + 1}",
                sample.images,
                sample.intrinsics,
                sample.extrinsics,
                [float(values[0])] * num_views,
                [interval] * num_views,
                num_depth,
                depths=depth,
                masks=mask,
                overwrite=overwrite,
            )
        )
    return written
