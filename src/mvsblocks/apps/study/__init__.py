"""The range study (``mvsblocks study``): CasMVSNet's fixed, UCSNet's variance and DDR-Net's learned ranges,
with and without the clamp-refined loss, trained under one budget and scored on exact ground truth.

See ``docs/study.md`` for the measured results and :mod:`mvsblocks.apps.study.run` for the study folder.
"""

from mvsblocks.apps.study.aggregate import aggregate_runs, coverage_curve, difference, length_histogram, mean_spread
from mvsblocks.apps.study.config import StudyConfig
from mvsblocks.apps.study.evaluate import evaluate_model
from mvsblocks.apps.study.run import REPORT_FILE, command_line, run_study
from mvsblocks.apps.study.scenes import EvalScene, study_scenes
from mvsblocks.apps.study.variants import VARIANTS, Variant, variant_config

__all__ = [
    "REPORT_FILE",
    "VARIANTS",
    "EvalScene",
    "StudyConfig",
    "Variant",
    "aggregate_runs",
    "command_line",
    "coverage_curve",
    "difference",
    "evaluate_model",
    "length_histogram",
    "mean_spread",
    "run_study",
    "study_scenes",
    "variant_config",
]
