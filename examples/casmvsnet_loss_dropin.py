"""A CasMVSNet-style training loop whose only change is the loss import.

CasMVSNet's ``train.py`` imports ``cas_mvsnet_loss`` from its ``models`` package and calls it as
``loss, depth_loss = model_loss(outputs, depth_gt_ms, mask_ms, dlossw=[...])``. Importing mvsblocks'
drop-in instead is the whole change: with DDR-Net outputs (which carry the clamp-refined depth) it
adds the paper's refined terms (β = 3, 0); with plain CasMVSNet outputs it is CasMVSNet's loss.

    python examples/casmvsnet_loss_dropin.py --steps 20          # toy size, runs in CI
"""

from __future__ import annotations

import argparse

import torch
from torch.utils.data import DataLoader

# --- the only change against CasMVSNet's train.py -----------------------------------------
# from models import cas_mvsnet_loss as model_loss
from mvsblocks.losses import cas_mvsnet_loss as model_loss
from mvsblocks.models import DDRNet, DDRNetConfig

# ------------------------------------------------------------------------------------------
from mvsblocks.synthetic import SyntheticMVSDataset


def train_sample(model, optimizer, sample, dlossw):
    """CasMVSNet's train_sample, unchanged apart from the model's construction."""
    model.train()
    optimizer.zero_grad()
    depth_gt_ms, mask_ms = sample["depth"], sample["mask"]
    outputs = model(sample["imgs"], sample["proj_matrices"], sample["depth_values"])
    loss, depth_loss = model_loss(outputs, depth_gt_ms, mask_ms, dlossw=dlossw)
    loss.backward()
    optimizer.step()
    return loss.item(), depth_loss.item()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--height", type=int, default=64)
    parser.add_argument("--width", type=int, default=96)
    parser.add_argument("--lr", type=float, default=1e-3)
    args = parser.parse_args()
    torch.manual_seed(0)
    dataset = SyntheticMVSDataset(4, seed=0, num_views=3, height=args.height, width=args.width, num_depth=192)
    loader = DataLoader(dataset, batch_size=1, shuffle=True)
    model = DDRNet(DDRNetConfig(num_hypotheses=(32, 16, 8)))
    optimizer = torch.optim.Adam(model.parameters(), lr=args.lr, betas=(0.9, 0.999))
    step = 0
    while step < args.steps:
        for sample in loader:
            loss, depth_loss = train_sample(model, optimizer, sample, dlossw=[0.5, 1.0, 2.0])
            print(f"step {step:3d}  loss {loss:8.3f}  last-stage depth loss {depth_loss:8.3f}")
            step += 1
            if step == args.steps:
                break


if __name__ == "__main__":
    main()
