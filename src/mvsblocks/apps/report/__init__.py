"""Reports: the demo (``mvsblocks demo``) and a report writer for depth maps, ranges and fused clouds.

:func:`run_demo` generates an analytic scene, reconstructs it with the shipped DDRNet, fuses a point
cloud, evaluates everything against the exact ground truth and writes a report folder;
:func:`write_report` writes such a folder (PNG figures, ``metrics.json``, ``metrics.md``, a static
``report.html``) from arrays, whatever produced them.
"""

from mvsblocks.apps.report.analysis import StageMaps, cloud_row, depth_row, json_ready, range_row, stage_maps
from mvsblocks.apps.report.config import DemoConfig
from mvsblocks.apps.report.demo import run_demo
from mvsblocks.apps.report.page import Figure, render_page
from mvsblocks.apps.report.preview import orbit_extrinsics, render_points
from mvsblocks.apps.report.tables import Table, metric_tables
from mvsblocks.apps.report.writer import REPORT_FILES, ReportInputs, write_report

__all__ = [
    "REPORT_FILES",
    "DemoConfig",
    "Figure",
    "ReportInputs",
    "StageMaps",
    "Table",
    "cloud_row",
    "depth_row",
    "json_ready",
    "metric_tables",
    "orbit_extrinsics",
    "range_row",
    "render_page",
    "render_points",
    "run_demo",
    "stage_maps",
    "write_report",
]
