"""The written depth maps as a lazy sequence of :class:`~mvsblocks.fusion.FusionView` for fusion.

Fusion streams over the views, so only the views it is looking at are in memory: each item is read
from the output folder (depth, confidence, image, cam) when it is indexed.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from mvsblocks.apps.reconstruct.out_dir import OutputPaths
from mvsblocks.fusion import FusionView
from mvsblocks.io import ViewPair, read_cam, read_image, read_pfm

__all__ = ["DiskViews", "fusion_pairs"]


class DiskViews(Sequence):
    """``views[i]`` is the :class:`FusionView` of view ``view_ids[i]``, read from ``out_dir``.

    Args:
        out_dir: a reconstruction output folder.
        view_ids: the views with complete outputs.
    """

    def __init__(self, out_dir: Path, view_ids: Sequence[int]) -> None:
        self.out_dir = Path(out_dir)
        self.view_ids = list(view_ids)

    def __len__(self) -> int:
        return len(self.view_ids)

    def __getitem__(self, index: int) -> FusionView:
        if not -len(self) <= index < len(self):
            raise IndexError(f"view index {index} is out of range [0, {len(self)})")
        paths = OutputPaths.of(self.out_dir, self.view_ids[index])
        cam = read_cam(paths.cam)
        depth = torch.from_numpy(read_pfm(paths.depth).copy())
        confidence = torch.from_numpy(read_pfm(paths.confidence).copy())
        image = torch.from_numpy(read_image(paths.image)).permute(2, 0, 1).contiguous()
        if depth.shape != confidence.shape or depth.shape != image.shape[1:]:
            raise ValueError(
                f"{paths.depth}: depth {tuple(depth.shape)}, confidence {tuple(confidence.shape)} and image "
                f"{tuple(image.shape[1:])} of view {self.view_ids[index]} must share one size"
            )
        return FusionView(
            depth,
            confidence,
            image,
            torch.from_numpy(cam.intrinsic.astype(np.float32)),
            torch.from_numpy(cam.extrinsic.astype(np.float32)),
        )


def fusion_pairs(pairs: Sequence[ViewPair], view_ids: Sequence[int]) -> list[list[int]]:
    """``pairs`` as fusion indices: for each of ``view_ids``, the positions of its sources that have depth.

    Example:
        >>> fusion_pairs([ViewPair(0, [(2, 1.0), (1, 0.5)]), ViewPair(2, [(0, 1.0)])], [0, 2])
        [[1], [0]]
    """
    index = {view: position for position, view in enumerate(view_ids)}
    sources = {pair.ref_view: pair.src_views for pair in pairs}
    return [[index[s] for s in sources[view] if s in index and s != view] for view in view_ids]
