"""Fusion written as it goes: each rank streams its share of the fused points to a part file, rank 0 joins them.

:func:`fuse_share` fuses a run of reference views (:func:`mvsblocks.fusion.fuse_views`) and appends each
view's points to a temporary part file in the output folder as soon as they are fused, so a rank holds one
reference view, one source view and one view's points at a time, whatever the number of views.
:func:`join_parts` writes ``fused.ply`` (atomically: :func:`mvsblocks.io.atomic_file`) as the PLY header
of the total count followed by the parts' records in order, copied in blocks. The parts of contiguous
shares joined in rank order are the one-process cloud's records in the one-process order, so the file is
byte for byte the one :func:`mvsblocks.io.write_ply` writes for :func:`mvsblocks.fusion.fuse_and_count`'s cloud.

A part file is named ``.fused-rank{r}.{token}.partial``: a writer's temporary that a resumed run removes
(:mod:`mvsblocks.apps.reconstruct.out_dir`).
"""

from __future__ import annotations

import os
import secrets
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Callable, Iterable, NamedTuple, Optional

from mvsblocks.fusion import FilterCounts, FusionConfig, FusionView
from mvsblocks.fusion.fuse import fuse_views
from mvsblocks.io import atomic_file
from mvsblocks.io.ply import check_cloud, empty_cloud, ply_header, vertex_records

__all__ = ["CloudPart", "fuse_share", "join_parts"]

Progress = Callable[..., Iterable]
#: The block size of the copy that joins the parts (bytes).
_BLOCK = 1 << 20


class CloudPart(NamedTuple):
    """One rank's share of a fused cloud.

    Attributes:
        path: the part file (PLY vertex records, no header), as a string.
        points: how many points it holds.
        counts: the :class:`~mvsblocks.fusion.FilterCounts` of its reference views, summed.
        required: the distinct numbers of consistent views its references required.
    """

    path: str
    points: int
    counts: FilterCounts
    required: tuple[int, ...]


def fuse_share(
    views: Sequence[FusionView],
    pairs: Sequence[Sequence[int]],
    config: FusionConfig,
    indices: Sequence[int],
    folder: Path,
    rank: int = 0,
    progress: Optional[Progress] = None,
) -> CloudPart:
    """Fuse the reference views ``indices`` of ``views`` into a new part file in ``folder``.

    Args:
        views: every view of the run (lazy, e.g. :class:`~mvsblocks.apps.reconstruct.fused_views.DiskViews`).
        pairs: ``pairs[i]`` the source indices of view ``i`` (all ``V`` views).
        config: the fusion thresholds.
        indices: the references of this share, in order.
        folder: where the part file is written (the output folder).
        rank: names the part file.
        progress: optional ``progress(iterable, **tqdm_kwargs)`` around the loop.

    Returns:
        :class:`CloudPart`; the caller joins it (:func:`join_parts`), which deletes it.

    Example:
        >>> import tempfile, torch
        >>> from mvsblocks.synthetic import Plane, horizontal_rig, render_depth
        >>> K, E = horizontal_rig(2, 8, 8, focal=20.0, baseline=1.0)
        >>> depth, _ = render_depth([Plane((0, 0, 50.0), (0, 0, -1.0))], K, E, 8, 8)
        >>> views = [FusionView(d, torch.ones(8, 8), torch.rand(3, 8, 8), k.float(), e.float())
        ...          for d, k, e in zip(depth, K, E)]
        >>> folder = Path(tempfile.mkdtemp())
        >>> parts = [fuse_share(views, [[1], [0]], FusionConfig(), [i], folder, rank=i) for i in (0, 1)]
        >>> join_parts(parts, folder / "fused.ply", normals=False), [p.points for p in parts]
        (112, [56, 56])
    """
    path = Path(folder) / f".fused-rank{rank}.{secrets.token_hex(6)}.partial"
    points, counts, required = 0, [], set()
    try:
        with open(path, "xb") as handle:
            for result in fuse_views(views, pairs, config, indices, progress):
                check_cloud(result.cloud)
                handle.write(vertex_records(result.cloud).tobytes())
                points += int(result.cloud.points.shape[0])
                counts.append(result.counts)
                required.update(result.required_views)
    except BaseException:
        path.unlink(missing_ok=True)  # a failed share leaves no part behind
        raise
    return CloudPart(str(path), points, FilterCounts.total(counts), tuple(sorted(required)))


def join_parts(parts: Sequence[CloudPart], target: Path, normals: bool, overwrite: bool = True) -> int:
    """Write ``target`` (a PLY) from ``parts`` in order, atomically; delete the parts; return the point count.

    Raises:
        ValueError: a part file's size is not its points times the record size (a part left incomplete).
    """
    record = vertex_records(empty_cloud(normals)).dtype.itemsize
    for part in parts:
        size = os.path.getsize(part.path)
        if size != part.points * record:
            raise ValueError(
                f"{part.path}: {size} bytes, not the {part.points} points of {record} bytes it should hold"
            )
    total = sum(part.points for part in parts)
    with atomic_file(target, overwrite=overwrite) as temporary, open(temporary, "wb") as out:
        out.write(ply_header(total, normals))
        for part in parts:
            with open(part.path, "rb") as source:
                shutil.copyfileobj(source, out, _BLOCK)
    for part in parts:
        Path(part.path).unlink(missing_ok=True)
    return total
