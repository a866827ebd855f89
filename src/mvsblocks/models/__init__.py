"""The reference DDR-Net: its config, stage module, default blocks, outputs and checkpoint IO."""

from mvsblocks.models.adapter import OfficialForward, official_outputs
from mvsblocks.models.builders import (
    RegularizerFactory,
    RemFactory,
    build_stage,
    default_feature_net,
    default_regularizer_factory,
    default_rem_factory,
    stage_sampler,
)
from mvsblocks.models.checkpoint import CheckpointError, load_checkpoint_file, load_state_dict_strict
from mvsblocks.models.config import DDRNetConfig
from mvsblocks.models.ddrnet import DDRNet, shipped_weights
from mvsblocks.models.official import load_official_checkpoint, official_config_for
from mvsblocks.models.outputs import DDRNetOutput, StageOutput
from mvsblocks.models.stage import DepthStage

__all__ = [
    "CheckpointError",
    "DDRNet",
    "DDRNetConfig",
    "DDRNetOutput",
    "DepthStage",
    "OfficialForward",
    "RegularizerFactory",
    "RemFactory",
    "StageOutput",
    "build_stage",
    "default_feature_net",
    "default_regularizer_factory",
    "default_rem_factory",
    "load_checkpoint_file",
    "load_official_checkpoint",
    "load_state_dict_strict",
    "official_config_for",
    "official_outputs",
    "shipped_weights",
    "stage_sampler",
]
