"""The options of :func:`mvsblocks.apps.panel.run_panel` (``mvsblocks panel``): methods, conditions and sizes.

Every field is a :func:`mvsblocks.settings.setting`, so the command-line flags and the docs table derive
from the declarations below.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from mvsblocks.apps.estimators import SWEEPS
from mvsblocks.settings import documented, setting
from mvsblocks.synthetic import CONDITIONS, TEXTURE_SOURCES
from mvsblocks.validation import check_choice, check_positive_int
from mvsblocks.validation.options import check_size_multiples

__all__ = ["BASELINES", "PanelConfig"]

#: The classical methods of the panel: the no-learning sweep and two stronger ones
#: (:data:`~mvsblocks.apps.estimators.SWEEPS`).
BASELINES = tuple(SWEEPS)


@documented
@dataclass(frozen=True)
class PanelConfig:
    """Which methods ``mvsblocks panel`` compares, on which held-out realistic scenes.

    Example:
        >>> PanelConfig(scenes=2).conditions[:2]
        ('mixed', 'textureless')
        >>> PanelConfig(conditions=("sunny",))
        Traceback (most recent call last):
        ...
        mvsblocks.validation.ChoiceError: `conditions` must be one of ('mixed', 'textureless', 'specular', \
'stereo', 'wide_baseline', 'far_range', 'low_light', 'noise'), got 'sunny'
    """

    weights: tuple[str, ...] = setting(
        ("synthetic", "synthetic-v1"),
        "Network weights to compare: shipped names (`DDRNet.pretrained`) or checkpoint files.",
        nargs="*",
    )
    baselines: tuple[str, ...] = setting(BASELINES, "Classical methods to compare.", choices=BASELINES, nargs="*")
    conditions: tuple[str, ...] = setting(tuple(CONDITIONS), "Conditions to evaluate.", choices=tuple(CONDITIONS))
    scenes: int = setting(12, "Scenes per condition.")
    seed: int = setting(1000, "Seed of the panel's scenes (mvsblocks train draws its scenes from seeds 0 and 1).")
    split: str = setting("heldout", "Texture sources of the scenes.", choices=tuple(TEXTURE_SOURCES))
    height: int = setting(192, "Image height (a multiple of 32).")
    width: int = setting(256, "Image width (a multiple of 32).")
    views: int = setting(3, "Views per scene (the stereo condition always has 2).")
    num_depth: int = setting(192, "D0, the planes of each scene's initial depth range.")
    out: Optional[str] = setting(None, "JSON file for the results (refused if it exists, unless --force).")
    force: bool = setting(False, "Replace an existing --out file.")
    device: Optional[str] = setting(None, "Torch device for the networks (default: cuda if available, else cpu).")

    def __post_init__(self) -> None:
        for name, choices in (("baselines", BASELINES), ("conditions", tuple(CONDITIONS))):
            values = tuple(getattr(self, name))
            object.__setattr__(self, name, values)
            for value in values:
                check_choice(value, name, choices)
        object.__setattr__(self, "weights", tuple(self.weights))
        if not self.weights and not self.baselines:
            raise ValueError("`weights` and `baselines` are both empty: nothing to evaluate")
        if not self.conditions:
            raise ValueError("`conditions` must name at least one condition")
        for weights in self.weights:
            if not (isinstance(weights, str) and weights):
                raise ValueError(f"`weights` must be non-empty names or paths, got {weights!r}")
        check_positive_int(self.scenes, "scenes")
        check_positive_int(self.views, "views", 2)
        check_positive_int(self.num_depth, "num_depth", 2)
        check_choice(self.split, "split", tuple(TEXTURE_SOURCES))
        check_size_multiples({"height": self.height, "width": self.width}, 32)
