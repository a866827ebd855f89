"""The evaluation panel: networks against classical plane sweeps on held-out realistic synthetic scenes.

``mvsblocks panel`` (:func:`run_panel` with a :class:`PanelConfig`) reports, per condition of
:data:`mvsblocks.synthetic.CONDITIONS` (texture-less, specular, 2-view stereo, wide baseline, far
range, low light, noise, mixed), the depth MAE, the bad-pixel rates at τ and 2τ (one and two pixels of
reprojection) and, for networks, the range coverage per stage. See ``docs/weights.md`` (the shipped weights
on it) and ``docs/training-history.md``.
"""

from mvsblocks.apps.panel.config import BASELINES, PanelConfig
from mvsblocks.apps.panel.run import (
    METRICS,
    estimate,
    load_methods,
    merge_reports,
    panel_datasets,
    panel_table,
    run_panel,
    scene_metrics,
)

__all__ = [
    "BASELINES",
    "METRICS",
    "PanelConfig",
    "estimate",
    "load_methods",
    "merge_reports",
    "panel_datasets",
    "panel_table",
    "run_panel",
    "scene_metrics",
]
