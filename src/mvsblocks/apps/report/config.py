"""The options of the demo report (``mvsblocks demo``), as a frozen settings dataclass.

Each field is a :func:`mvsblocks.settings.setting`, so the command line derives its flags from it, and
``__post_init__`` refuses a bad value before anything is computed or written.

Example:
    >>> DemoConfig().out, DemoConfig().resolved_max_size, DemoConfig(height=64, width=96).resolved_max_size
    ('mvsblocks_demo', 160, 96)
    >>> DemoConfig(height=100)
    Traceback (most recent call last):
    ...
    mvsblocks.validation.RangeError: `height` must be a multiple of 32, e.g. 96 or 128; got 100
"""

from __future__ import annotations

from dataclasses import dataclass

from mvsblocks.models.config import DDRNetConfig
from mvsblocks.settings import documented, setting
from mvsblocks.validation import check_positive_int
from mvsblocks.validation.options import check_size_multiple, check_size_multiples

__all__ = ["DemoConfig"]


@documented
@dataclass(frozen=True)
class DemoConfig:
    """Options of the demo: one analytic scene, reconstructed, fused and evaluated into a report folder."""

    out: str = setting("mvsblocks_demo", "Report folder (refused if it exists and is not empty, unless --force).")
    seed: int = setting(0, "Seed of the analytic scene.")
    views: int = setting(5, "V, the views of the scene (each one a reference for the fused cloud).", metavar="V")
    height: int = setting(256, "Image height (a multiple of 32).", metavar="H")
    width: int = setting(320, "Image width (a multiple of 32).", metavar="W")
    planes: int = setting(96, "D0, the planes of the initial sweep (and of the plane-sweep baseline).", metavar="D0")
    max_size: int = setting(
        160, "Longest image side fed to the network for the fused cloud (0: the image size).", metavar="PX"
    )
    force: bool = setting(False, "Replace the demo's files in an existing report folder.")

    def __post_init__(self) -> None:
        if not isinstance(self.out, str) or not self.out:
            raise ValueError(f"`out` must name a folder, got {self.out!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ValueError(f"`seed` must be an integer, got {self.seed!r}")
        check_positive_int(self.views, "views", 3)  # fusion needs a reference and two consistent sources
        check_positive_int(self.planes, "planes", 2)
        multiple = DDRNetConfig().size_multiple
        check_size_multiples({"height": self.height, "width": self.width}, multiple)
        if self.max_size != 0:
            check_size_multiple(self.max_size, "max_size", multiple)

    @property
    def resolved_max_size(self) -> int:
        """``max_size``, at most the longest image side (which 0 stands for)."""
        longest = max(self.height, self.width)
        return min(self.max_size, longest) if self.max_size else longest
