"""A toy report input built by hand: a slanted plane seen by a pinhole camera, with exact depth."""

from __future__ import annotations

import torch

from mvsblocks.apps.report import ReportInputs, StageMaps, depth_row, range_row

HEIGHT, WIDTH = 32, 48


def _intrinsics(scale: float = 1.0) -> torch.Tensor:
    f = 40.0 * scale
    return torch.tensor([[f, 0.0, (WIDTH * scale - 1) / 2], [0.0, f, (HEIGHT * scale - 1) / 2], [0.0, 0.0, 1.0]])


def plane_depth(height: int, width: int) -> torch.Tensor:
    """Depth 100 + 10 * (column / width): a plane slanted left to right."""
    return 100.0 + 10.0 * torch.arange(width, dtype=torch.float32)[None].expand(height, width) / width


def plane_points(height: int = HEIGHT, width: int = WIDTH) -> torch.Tensor:
    """The back-projected pixels of the plane (world = camera frame), ``(H * W, 3)``."""
    K = _intrinsics(height / HEIGHT)
    depth = plane_depth(height, width)
    v, u = torch.meshgrid(torch.arange(height, dtype=torch.float32), torch.arange(width, dtype=torch.float32),
                          indexing="ij")  # fmt: skip
    x = (u - K[0, 2]) / K[0, 0] * depth
    y = (v - K[1, 2]) / K[1, 1] * depth
    return torch.stack([x, y, depth], -1).reshape(-1, 3)


def toy_inputs(with_nan: bool = True, with_cloud: bool = True) -> ReportInputs:
    """A complete :class:`ReportInputs` at 32x48 with three stages and a hand-made cloud row."""
    gen = torch.Generator().manual_seed(0)
    gt = plane_depth(HEIGHT, WIDTH)
    mask = torch.ones(HEIGHT, WIDTH, dtype=torch.bool)
    mask[:4] = False
    noisy = gt + torch.randn(HEIGHT, WIDTH, generator=gen)
    if with_nan:
        noisy[10, 10] = float("nan")
    depths = {"plane sweep": noisy, "net <b>": gt + 0.1}
    stages = []
    for k, scale in enumerate((0.25, 0.5, 1.0)):
        h, w = int(HEIGHT * scale), int(WIDTH * scale)
        target = plane_depth(h, w)
        half = torch.full((h, w), 8.0 / 2**k) + torch.rand(h, w, generator=gen)
        c = torch.rand(h, w, generator=gen) * 0.5 + 0.5 if k < 2 else None
        stages.append(
            StageMaps(target + 0.2, target - half, target + half, target, torch.ones(h, w, dtype=torch.bool), c)
        )
    thresholds = (1.0, 2.0, 4.0)
    points = plane_points()
    colors = torch.randint(0, 256, points.shape, generator=gen, dtype=torch.uint8)
    cloud = {"points": points.shape[0], "tau": 1.0, "accuracy": 0.5, "completeness": 0.7, "overall": 0.6,
             "precision": 0.9, "recall": 0.8, "fscore": 0.85}  # fmt: skip
    metrics = {
        "depth": {name: depth_row(d, gt, mask, thresholds) for name, d in depths.items()},
        "ranges": {f"stage{k + 1}": range_row(s) for k, s in enumerate(stages)},
        "cloud": cloud if with_cloud else None,
    }
    return ReportInputs(
        image=torch.rand(3, HEIGHT, WIDTH, generator=gen), target=gt, mask=mask, depths=depths, interval=1.0,
        stages=stages, points=points if with_cloud else None, colors=colors if with_cloud else None,
        intrinsics=_intrinsics(), extrinsics=torch.eye(4), metrics=metrics,
        run={"seed": 0, "scene": "toy plane", "time: total": "0.0 s"},
    )  # fmt: skip
