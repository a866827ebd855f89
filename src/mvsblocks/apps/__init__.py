"""The applications built on the blocks: reconstruction, training, evaluation, reports, panels, studies, the CLI.

The blocks (:mod:`mvsblocks.geometry`, :mod:`~mvsblocks.cost`, :mod:`~mvsblocks.regression`,
:mod:`~mvsblocks.ranges`, :mod:`~mvsblocks.losses`, :mod:`~mvsblocks.nn`, :mod:`~mvsblocks.models`) and the
layers beside them (:mod:`mvsblocks.io`, :mod:`~mvsblocks.data`, :mod:`~mvsblocks.synthetic`,
:mod:`~mvsblocks.fusion`, :mod:`~mvsblocks.metrics`, :mod:`~mvsblocks.baselines`) import nothing from here.

- :mod:`~mvsblocks.apps.estimators`: the one depth-estimator interface (the network or a classical sweep)
  that the applications share.
- :mod:`~mvsblocks.apps.reconstruct`: photos or a COLMAP model in, depth maps and a fused cloud out.
- :mod:`~mvsblocks.apps.training`: ``mvsblocks train``, checkpoints, resuming, weight averaging.
- :mod:`~mvsblocks.apps.evaluation`: ``mvsblocks evaluate`` of a reconstruction or a model.
- :mod:`~mvsblocks.apps.report`: ``mvsblocks demo`` and its report page.
- :mod:`~mvsblocks.apps.panel`: the held-out synthetic panel; :mod:`~mvsblocks.apps.study`: the range study.
- :mod:`~mvsblocks.apps.cli`: the ``mvsblocks`` command.
"""

__all__: list[str] = []
