"""The evaluation panel: networks against classical plane sweeps on held-out realistic synthetic scenes.

``mvsblocks panel`` (:func:`run_panel` with a :class:`PanelConfig`) reports, per condition of
:data:`mvsblocks.data.synthetic.CONDITIONS` (texture-less, specular, 2-view stereo, wide baseline, far
range, low light, noise, mixed), the depth MAE, the bad-pixel rates at τ and 2τ (one and two pixels of
reprojection) and, for networks, the range coverage per stage. See ``docs/weights.md``.
"""

from mvsblocks.panel.config import BASELINES, PanelConfig
from mvsblocks.panel.methods import PanelMethod, estimate, load_methods
from mvsblocks.panel.run import METRICS, merge_reports, panel_datasets, panel_table, run_panel, scene_metrics

__all__ = [
    "BASELINES",
    "METRICS",
    "PanelConfig",
    "PanelMethod",
    "estimate",
    "load_methods",
    "merge_reports",
    "panel_datasets",
    "panel_table",
    "run_panel",
    "scene_metrics",
]
