"""The reference DDR-Net: its config, stage module, default blocks, outputs and checkpoint IO."""

from mvsblocks.models.builders import (
    RegularizerFactory,
    RemFactory,
    build_stage,
    default_feature_net,
    default_regularizer_factory,
    default_rem_factory,
    stage_sampler,
)
from mvsblocks.models.checkpoint import (
    CheckpointError,
    load_checkpoint_file,
    load_state_dict_strict,
    state_dict_of,
)
from mvsblocks.models.config import CLAMP_POLICIES, DDRNetConfig
from mvsblocks.models.ddrnet import DDRNet, shipped_weights
from mvsblocks.models.official import detect_kind, load_official_checkpoint, official_config_for
from mvsblocks.models.official_keys import library_to_official_keys, official_to_library_keys
from mvsblocks.models.outputs import DDRNetOutput, StageOutput
from mvsblocks.models.stage import DepthStage, StageResult

__all__ = [
    "CLAMP_POLICIES",
    "CheckpointError",
    "DDRNet",
    "DDRNetConfig",
    "DDRNetOutput",
    "DepthStage",
    "RegularizerFactory",
    "RemFactory",
    "StageOutput",
    "StageResult",
    "build_stage",
    "default_feature_net",
    "default_regularizer_factory",
    "default_rem_factory",
    "detect_kind",
    "library_to_official_keys",
    "load_checkpoint_file",
    "load_official_checkpoint",
    "load_state_dict_strict",
    "official_config_for",
    "official_to_library_keys",
    "shipped_weights",
    "stage_sampler",
    "state_dict_of",
]
