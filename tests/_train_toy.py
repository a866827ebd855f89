"""The toy training run the trainer tests share: 32x64 images, 2 views, (16, 8, 8) hypotheses, 2 epochs of
2 steps (about 0.2 s per step on one CPU thread)."""

from mvsblocks.apps.training import TrainConfig
from mvsblocks.models import DDRNetConfig

TOY_CONFIG = TrainConfig(
    device="cpu",
    model=DDRNetConfig(num_hypotheses=(16, 8, 8)),
    height=32,
    width=64,
    views=2,
    num_depth=32,
    train_size=4,
    val_size=2,
    batch_size=2,
    epochs=2,
)
