"""The reference DDR-Net, its config, stage module, outputs and official checkpoint IO."""

from mvsblocks.models.checkpoint import (
    CheckpointError,
    library_to_official_keys,
    load_checkpoint_file,
    load_official_checkpoint,
    official_to_library_keys,
)
from mvsblocks.models.config import CLAMP_POLICIES, DDRNetConfig
from mvsblocks.models.ddrnet import DDRNet
from mvsblocks.models.outputs import DDRNetOutput, StageOutput
from mvsblocks.models.stage import DepthStage, StageResult

__all__ = [
    "CLAMP_POLICIES",
    "CheckpointError",
    "DDRNet",
    "DDRNetConfig",
    "DDRNetOutput",
    "DepthStage",
    "StageOutput",
    "StageResult",
    "library_to_official_keys",
    "load_checkpoint_file",
    "load_official_checkpoint",
    "official_to_library_keys",
]
