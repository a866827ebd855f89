"""The frozen options of :func:`mvsblocks.reconstruct.reconstruct` (``mvsblocks reconstruct``) and its result.

Every field is a :func:`mvsblocks.settings.setting`, so the command-line flags derive from the
declarations below; the fusion thresholds are the nested :class:`~mvsblocks.fusion.FusionConfig`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple, Optional

from mvsblocks._checks import check_positive_int
from mvsblocks.fusion import FusionConfig
from mvsblocks.settings import documented, setting

__all__ = ["MIN_SIZE", "ReconstructConfig", "ReconstructResult"]

#: The smallest ``max_size``: one multiple of the 3-stage network's 32-pixel size step.
MIN_SIZE = 32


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
        ValueError: `num_views` must be an integer >= 2, got 1
    """

    checkpoint: Optional[str] = setting(
        None,
        "Network weights: an official DDR-Net/CasMVSNet checkpoint or an `mvsblocks train` checkpoint "
        "(default: the shipped `synthetic` weights).",
    )
    max_size: int = setting(
        640, "Longest image side fed to the network; images are downscaled to it, then cropped to multiples of 32."
    )
    num_views: int = setting(5, "Views per depth map: the reference and its best source views.")
    num_depth: int = setting(192, "Planes of the initial sweep when the cams give no depth_num (and for COLMAP).")
    images: Optional[str] = setting(None, "Image folder of a bare COLMAP sparse model given as INPUT.")
    force: bool = setting(False, "Replace the outputs of another run in the output folder.")
    device: Optional[str] = setting(None, "Torch device (default: cuda if available, else cpu).")
    fusion: FusionConfig = setting(FusionConfig(), "Depth-map filtering and fusion thresholds.")  # noqa: RUF009

    def __post_init__(self) -> None:
        check_positive_int(self.max_size, "max_size", MIN_SIZE)
        check_positive_int(self.num_views, "num_views", 2)
        check_positive_int(self.num_depth, "num_depth", 2)
        for name in ("checkpoint", "images", "device"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, str) and value):
                raise ValueError(f"`{name}` must be a non-empty string or None, got {value!r}")
        if not isinstance(self.force, bool):
            raise ValueError(f"`force` must be a bool, got {self.force!r}")
        if not isinstance(self.fusion, FusionConfig):
            raise ValueError(f"`fusion` must be a FusionConfig, got {type(self.fusion).__name__}")


class ReconstructResult(NamedTuple):
    """What :func:`~mvsblocks.reconstruct.reconstruct` wrote.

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
