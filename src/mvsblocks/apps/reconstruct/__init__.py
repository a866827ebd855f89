"""From calibrated photos to depth maps and a fused point cloud (``mvsblocks reconstruct``).

:func:`reconstruct` takes an evaluation-layout scan or a COLMAP model (TEXT or BINARY, distorted or
not), runs DDRNet (or, with ``method="plane-sweep"``, the classical plane sweep of
:func:`mvsblocks.baselines.classical_plane_sweep`) on every view and fuses the depth maps with
:func:`mvsblocks.fusion.fuse_depth_maps`. Its options are the fields of :class:`ReconstructConfig`.

Modules: :mod:`~.sources` (what the input is), :mod:`~.colmap_input` (COLMAP to the evaluation layout),
:mod:`~.views` (fitting and batching), :mod:`~.estimators` (network or plane sweep, on
:mod:`mvsblocks.apps.estimators`), :mod:`~.depth_stage`,
:mod:`~.out_dir` (output layout, resume and ``force``), :mod:`~.fused_views`, :mod:`~.previews`,
:mod:`~.pipeline`.
"""

from mvsblocks.apps.reconstruct.config import ReconstructConfig, ReconstructResult
from mvsblocks.apps.reconstruct.pipeline import reconstruct
from mvsblocks.apps.reconstruct.previews import colorize_depth
from mvsblocks.apps.reconstruct.sources import SceneInput, detect_input

__all__ = [
    "ReconstructConfig",
    "ReconstructResult",
    "SceneInput",
    "colorize_depth",
    "detect_input",
    "reconstruct",
]
