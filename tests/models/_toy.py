"""A toy rig for model tests: V cameras on a horizontal baseline looking at a textured scene."""

from __future__ import annotations

import torch

from mvsblocks.geometry import Cameras


def toy_inputs(B: int = 1, V: int = 3, H: int = 64, W: int = 64, seed: int = 0, depth_offsets=None):
    g = torch.Generator().manual_seed(seed)
    imgs = torch.rand(B, V, 3, H, W, generator=g)
    K = torch.tensor([[80.0, 0, (W - 1) / 2], [0, 80.0, (H - 1) / 2], [0, 0, 1]])
    E = torch.eye(4).repeat(B, V, 1, 1)
    for v in range(V):
        E[:, v, 0, 3] = -20.0 * v
    cams = Cameras(K.expand(B, V, 3, 3).clone(), E)
    offsets = depth_offsets if depth_offsets is not None else [0.0] * B
    depth_values = torch.stack([torch.linspace(425.0, 935.0, 192) + o for o in offsets])
    return imgs, cams, depth_values
