"""Training DDRNet (and the CasMVSNet / UCSNet baselines): :func:`train` and ``mvsblocks train``.

Programmatic use::

    from mvsblocks.models import DDRNetConfig
    from mvsblocks.apps.training import TrainConfig, train

    config = TrainConfig(out="runs/toy", model=DDRNetConfig(num_hypotheses=(16, 8, 8)), height=64, width=64)
    result = train(config.replace(epochs=2))
    result.checkpoint, result.metrics[-1]["mae"]

Command line: ``mvsblocks train --out runs/toy --data synthetic --epochs 2`` (see ``docs/training.md``),
also under ``torchrun --nproc_per_node=N -m mvsblocks train ...``. Every flag is a :class:`TrainConfig`
field or a field of its ``model`` (:class:`~mvsblocks.models.DDRNetConfig`); :func:`run_from_args` is the
command's one entry.

Modules: :mod:`~.config` (the options), :mod:`~.options` (flags, files, resume precedence),
:mod:`~.loop` (the loop), :mod:`~.data`, :mod:`~.checkpoint`, :mod:`~.run_folder`, :mod:`~.distributed`,
:mod:`~.validation`, :mod:`~.guard` (non-finite steps), :mod:`~.checksum` (checkpoint checksums),
:mod:`~.initial_weights` (``init_weights``: the weights a new run starts from), :mod:`~.average` (the
mean of several checkpoints, ``mvsblocks average``).
"""

from mvsblocks.apps.training.average import AverageConfig, average_weights, write_average
from mvsblocks.apps.training.checkpoint import model_config_from_dict, read_training_checkpoint
from mvsblocks.apps.training.config import TrainConfig, lr_milestones
from mvsblocks.apps.training.loop import NonFiniteError, TrainResult, train
from mvsblocks.apps.training.options import add_train_arguments, options_table, run_from_args
from mvsblocks.apps.training.run_folder import METRICS_FILE

__all__ = [
    "METRICS_FILE",
    "AverageConfig",
    "NonFiniteError",
    "TrainConfig",
    "TrainResult",
    "add_train_arguments",
    "average_weights",
    "lr_milestones",
    "model_config_from_dict",
    "options_table",
    "read_training_checkpoint",
    "run_from_args",
    "train",
    "write_average",
]
