"""REM in your own network: a minimal two-stage coarse-to-fine MVS net (not DDRNet) with a learned range.

Stage 1 sweeps the scene's whole depth range with planes shared by every pixel, builds a variance cost
volume (``CostVolume``), regularises it with a tiny 3D CNN and soft-argmins it. ``REM`` reads stage 1's
probability volume (detached, ``D`` as channels) and gives the uncertainty ``C``; the library's learned
sampler (``make_sampler("learned", ...)``, paper Eq. 4) turns it into per-pixel hypotheses in
``[L - λC, L + λC]`` around stage 1's depth ``L``, and stage 2 builds its cost volume on them.

It trains for a few steps on analytic synthetic scenes with the library's multi-stage loss (smooth-L1 per
stage plus the clamp-refined term of stage 1, paper Eq. 8), printing ``step k: loss ...``, then reports
how often stage 2's range covers the exact ground truth on a held-out scene (``range_stats``). A few
dozen steps show the wiring and a first rise of the coverage, not a trained model.

    python examples/rem_in_your_net.py
    python examples/rem_in_your_net.py --steps 200 --height 96 --width 128
"""

from __future__ import annotations

import argparse

import torch
import torch.nn.functional as F
from torch import nn
from torch.utils.data import DataLoader

from mvsblocks import REM, CostVolume, MultiStageDepthLoss, SceneRange, SoftArgmin, make_sampler
from mvsblocks.geometry import casmvsnet_projection_matrices
from mvsblocks.metrics import depth_errors, range_stats
from mvsblocks.ranges import PreviousStage, uniform_hypotheses
from mvsblocks.synthetic import SyntheticMVSDataset

#: planes of the dataset's sweep (``Δ0 = range / D0``), of stage 1 and of stage 2, and stage 2's ratio ``r``
NUM_DEPTH, STAGE1_PLANES, STAGE2_PLANES, STAGE2_RATIO = 192, 32, 16, 2.0
#: views per scene (reference + sources)
NUM_VIEWS = 3


def conv_relu(in_channels: int, out_channels: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(in_channels, out_channels, 3, stride, padding=1), nn.ReLU(inplace=True))


class TinyFeatures(nn.Module):
    """Image ``(N, 3, H, W)`` → features ``(N, C, H/4, W/4)`` for stage 1 and ``(N, C, H/2, W/2)`` for stage 2."""

    def __init__(self, channels: int = 8) -> None:
        super().__init__()
        self.to_half = nn.Sequential(conv_relu(3, 8, 2), conv_relu(8, 8))
        self.to_quarter = nn.Sequential(conv_relu(8, 16, 2), conv_relu(16, 16))
        self.head1 = nn.Conv2d(16, channels, 1)
        self.head2 = nn.Conv2d(8, channels, 1)

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        half = self.to_half(images)
        coarse = self.head1(self.to_quarter(half))
        fine = self.head2(half) + F.interpolate(coarse, size=half.shape[-2:], mode="nearest")
        return coarse, fine


class TinyRegularizer(nn.Module):
    """Cost volume ``(B, C, D, H, W)`` → logits ``(B, D, H, W)`` (larger is more likely)."""

    def __init__(self, channels: int, width: int = 8) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv3d(channels, width, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv3d(width, width, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv3d(width, 1, 3, padding=1),
        )

    def forward(self, volume: torch.Tensor) -> torch.Tensor:
        return self.body(volume).squeeze(1)


class TwoStageNet(nn.Module):
    """Full sweep → REM → learned per-pixel range → fine sweep.

    Shape:
        - images ``(B, V, 3, H, W)``; proj ``{"stage1": (B, V, 2, 4, 4), "stage2": ...}`` (CasMVSNet layout,
          stage1 at H/4, stage2 at H/2); depth_values ``(B, D0)``
        - output: ``{"stage1": {...}, "stage2": {...}}`` depth maps ``(B, h, w)`` and stage 2's range
    """

    def __init__(self, channels: int = 8) -> None:
        super().__init__()
        self.features = TinyFeatures(channels)
        self.cost_volume = CostVolume("variance")
        self.regularizers = nn.ModuleList([TinyRegularizer(channels), TinyRegularizer(channels)])
        self.soft_argmin = SoftArgmin("logits")
        self.rem = REM(STAGE1_PLANES)  # (B, D1, h, w) → C (B, h, w); detaches its input by default
        # half-width λC with the official λ = 1.5 · (D2 / 2) · r · Δ0, clamped to the scene's range
        self.sampler = make_sampler("learned", STAGE2_PLANES, STAGE2_RATIO)

    def view_features(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        B, V = images.shape[:2]
        coarse, fine = self.features(images.flatten(0, 1))
        return coarse.unflatten(0, (B, V)), fine.unflatten(0, (B, V))  # (B, V, C, h, w) each

    def forward(self, images: torch.Tensor, proj: dict[str, torch.Tensor], depth_values: torch.Tensor) -> dict:
        coarse, fine = self.view_features(images)
        scene = SceneRange.from_depth_values(depth_values)
        # stage 1: D1 fronto-parallel planes (B, D1) over the whole range, the same at every pixel
        planes = uniform_hypotheses(scene.sweep_min, scene.sweep_max, STAGE1_PLANES)
        volume = self.cost_volume(coarse, casmvsnet_projection_matrices(proj["stage1"]), planes)
        first = self.soft_argmin(self.regularizers[0](volume), planes)
        uncertainty = self.rem(first.probability)
        # the sampler reads the previous stage detached, except C: stage 2's depth trains REM through it
        prev = PreviousStage(first.depth.detach(), first.probability.detach(), planes, uncertainty)
        sample = self.sampler(prev, scene, tuple(fine.shape[-2:]))  # hypotheses (B, D2, H/2, W/2)
        lo, hi = self.sampler.bounds(prev, scene)  # the same range at stage 1's resolution
        # stage 2: warp at the detached hypotheses, regress with the live ones (as DepthStage does)
        volume = self.cost_volume(fine, casmvsnet_projection_matrices(proj["stage2"]), sample.hypotheses.detach())
        second = self.soft_argmin(self.regularizers[1](volume), sample.hypotheses)
        stage1 = {"depth": first.depth, "probability": first.probability, "hypotheses": planes}
        stage2 = {"depth": second.depth, "range_lo": lo, "range_hi": hi}  # the range stage 2 sampled
        return {"stage1": stage1, "stage2": stage2, "range": sample, "uncertainty": uncertainty}


def scenes(length: int, seed: int, height: int, width: int) -> DataLoader:
    """Batches of one analytic scene with exact depth (CasMVSNet batch dicts), deterministic in ``seed``."""
    data = SyntheticMVSDataset(length, seed, NUM_VIEWS, height, width, num_depth=NUM_DEPTH)
    return DataLoader(data, batch_size=1, shuffle=False)


def train(model: TwoStageNet, steps: int, height: int, width: int, lr: float) -> None:
    # α = (1, 2) on the two depth maps, β = 3 on stage 1's clamp-refined depth (within stage2's range_lo, range_hi)
    loss_fn = MultiStageDepthLoss(dlossw=(1.0, 2.0), refined_weights=(3.0,))
    optimizer = torch.optim.Adam(model.parameters(), lr=lr)
    model.train()
    for step, batch in enumerate(scenes(steps, 0, height, width)):
        outputs = model(batch["imgs"], batch["proj_matrices"], batch["depth_values"])
        loss, last = loss_fn(outputs, batch["depth"], batch["mask"])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        mean_c = float(outputs["uncertainty"].detach().mean())
        print(f"step {step}: loss {loss.item():.4f}  stage-2 depth loss {last.item():.4f}  mean C {mean_c:.3f}")


@torch.no_grad()
def evaluate(model: TwoStageNet, height: int, width: int) -> None:
    """Depth error and stage-2 range coverage on a held-out scene (dataset seed 1)."""
    batch = next(iter(scenes(1, 1, height, width)))
    model.eval()
    outputs = model(batch["imgs"], batch["proj_matrices"], batch["depth_values"])
    gt, mask = batch["depth"]["stage2"], batch["mask"]["stage2"]
    errors = depth_errors(outputs["stage2"]["depth"], gt, mask)
    stats = range_stats(outputs["range"].lo, outputs["range"].hi, gt, mask)
    print(f"held-out stage-2 depth MAE {errors.mae:.3f} (median {errors.median:.3f})")
    print(f"stage-2 range coverage {stats.coverage:.4f} (mean length {stats.mean_length:.3f}, {stats.count} pixels)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60, help="training steps, >= 1 (one new scene each)")
    parser.add_argument("--height", type=int, default=64, help="image height, a multiple of 32")
    parser.add_argument("--width", type=int, default=96, help="image width, a multiple of 32")
    parser.add_argument("--lr", type=float, default=3e-3, help="Adam learning rate")
    args = parser.parse_args()
    torch.manual_seed(0)
    model = TwoStageNet()
    train(model, args.steps, args.height, args.width, args.lr)
    evaluate(model, args.height, args.width)


if __name__ == "__main__":
    main()
