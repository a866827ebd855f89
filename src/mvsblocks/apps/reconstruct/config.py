"""The frozen options of :func:`mvsblocks.apps.reconstruct.reconstruct` (``mvsblocks reconstruct``) and its result.

Every field is a :func:`mvsblocks.settings.setting`, so the command-line flags derive from the
declarations below; the fusion thresholds are the nested :class:`~mvsblocks.fusion.FusionConfig`.
``method`` picks the depth estimator: the network, or :func:`mvsblocks.baselines.classical_plane_sweep`
with the ``sweep_*`` fields (whose rules are the function's, checked here under the field names).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple, Optional

from mvsblocks.baselines import AGGREGATIONS, COSTS, validate_sweep_options
from mvsblocks.fusion import FusionConfig
from mvsblocks.settings import documented, setting
from mvsblocks.validation import check_choice, check_positive_int

__all__ = ["METHODS", "MIN_SIZE", "NETWORK", "PLANE_SWEEP", "ReconstructConfig", "ReconstructResult"]

#: The smallest ``max_size``: one multiple of the 3-stage network's 32-pixel size step.
MIN_SIZE = 32
#: The depth estimators of ``--method``.
NETWORK, PLANE_SWEEP = "network", "plane-sweep"
METHODS = (NETWORK, PLANE_SWEEP)


@documented
@dataclass(frozen=True)
class ReconstructConfig:
    """How images become depth maps and a fused point cloud.

    Example:
        >>> ReconstructConfig(max_size=320).num_views
        5
        >>> ReconstructConfig(num_views=1)
        Traceback (most recent call last):
        ...
        mvsblocks.validation.RangeError: `num_views` must be an integer >= 2, got 1
        >>> ReconstructConfig(method="plane-sweep", sweep_window=4)
        Traceback (most recent call last):
        ...
        ValueError: `sweep_window` must be odd, got 4
    """

    method: str = setting(
        NETWORK,
        "Depth estimator: the DDRNet network, or a classical plane sweep with no learned weights "
        "(the --sweep-* options).",
        choices=METHODS,
    )
    checkpoint: Optional[str] = setting(
        None,
        "Network weights: a shipped name (`synthetic-v2`, to pin a version), an official DDR-Net/CasMVSNet "
        "checkpoint or an `mvsblocks train` checkpoint (default: the shipped `synthetic` weights).",
    )
    max_size: int = setting(
        640, "Longest image side fed to the network; images are downscaled to it, then cropped to multiples of 32."
    )
    num_views: int = setting(5, "Views per depth map: the reference and its best source views.")
    num_depth: int = setting(192, "Planes of the initial sweep when the cams give no depth_num (and for COLMAP).")
    images: Optional[str] = setting(None, "Image folder of a bare COLMAP sparse model given as INPUT.")
    model: Optional[int] = setting(
        None,
        "Which numbered model of a COLMAP workspace's sparse/ folder (sparse/N) to use "
        "(default: the one with the most registered images).",
    )
    depth_range: Optional[tuple[float, float]] = setting(
        None,
        "Depth range of every view, NEAR FAR in scene units (default: from the sparse points of a COLMAP model, "
        "widened by a low-resolution probe where the points leave the scene open; an evaluation-layout scan's cams).",
        nargs=2,
        metavar=("NEAR", "FAR"),
    )
    force: bool = setting(False, "Replace the outputs of another run in the output folder.")
    device: Optional[str] = setting(None, "Torch device (default: cuda if available, else cpu).")
    sweep_cost: str = setting(
        "census", "Plane-sweep matching cost: census (Hamming), zncc (1 - ZNCC) or variance.", choices=COSTS
    )
    sweep_window: int = setting(5, "Odd side of the plane sweep's matching window (pixels).")
    sweep_aggregation: str = setting(
        "guided",
        "Plane-sweep cost aggregation per depth plane (guided: guided filter on the grey reference).",
        choices=AGGREGATIONS,
    )
    sweep_radius: int = setting(4, "Radius r of the plane sweep's aggregation window, (2r+1) x (2r+1) pixels.")
    sweep_eps: float = setting(1e-4, "Guided-filter regularisation of the plane sweep, in squared [0, 1] intensities.")
    sweep_subpixel: bool = setting(True, "Refine the plane sweep's depth between neighbouring planes (parabola fit).")
    fusion: FusionConfig = setting(FusionConfig(), "Depth-map filtering and fusion thresholds.")  # noqa: RUF009

    def __post_init__(self) -> None:
        check_choice(self.method, "method", METHODS)
        if self.method == PLANE_SWEEP and self.checkpoint is not None:
            raise ValueError(
                "`checkpoint` gives network weights, which `method` plane-sweep does not use; "
                "drop `checkpoint`, or use `method` network"
            )
        validate_sweep_options(
            self.sweep_cost, self.sweep_window, self.sweep_aggregation, self.sweep_radius, self.sweep_eps, "sweep_"
        )
        if not isinstance(self.sweep_subpixel, bool):
            raise ValueError(f"`sweep_subpixel` must be a bool, got {self.sweep_subpixel!r}")
        check_positive_int(self.max_size, "max_size", MIN_SIZE)
        check_positive_int(self.num_views, "num_views", 2)
        check_positive_int(self.num_depth, "num_depth", 2)
        for name in ("checkpoint", "images", "device"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, str) and value):
                raise ValueError(f"`{name}` must be a non-empty string or None, got {value!r}")
        _check_depth_range(self.depth_range)
        if self.model is not None and (
            isinstance(self.model, bool) or not isinstance(self.model, int) or self.model < 0
        ):
            raise ValueError(f"`model` must be an integer >= 0 (the N of sparse/N) or None, got {self.model!r}")
        if not isinstance(self.force, bool):
            raise ValueError(f"`force` must be a bool, got {self.force!r}")
        if not isinstance(self.fusion, FusionConfig):
            raise ValueError(f"`fusion` must be a FusionConfig, got {type(self.fusion).__name__}")


def _check_depth_range(depth_range: object) -> None:
    if depth_range is None:
        return
    numbers = isinstance(depth_range, tuple) and len(depth_range) == 2
    numbers = numbers and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in depth_range)
    if not (numbers and all(math.isfinite(v) for v in depth_range) and 0 < depth_range[0] < depth_range[1]):
        raise ValueError(f"`depth_range` must be two finite numbers 0 < NEAR < FAR (scene units), got {depth_range!r}")


class ReconstructResult(NamedTuple):
    """What :func:`~mvsblocks.apps.reconstruct.reconstruct` wrote.

    Attributes:
        out_dir: the output folder.
        depth_paths: ``depths/{view:08d}.pfm`` of every view that has a depth map, in view order.
        ply: the fused cloud ``fused.ply``.
        num_points: points in the fused cloud.
        skipped_views: views whose depth maps an earlier run had already written.
    """

    out_dir: Path
    depth_paths: list[Path]
    ply: Path
    num_points: int
    skipped_views: int
