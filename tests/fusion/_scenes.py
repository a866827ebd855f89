"""Analytic scenes for the fusion tests: a sphere in front of a plane seen by a DTU-like rig."""

from __future__ import annotations

import torch

from mvsblocks.fusion import FusionView
from mvsblocks.geometry import project_points
from mvsblocks.synthetic import Plane, Sphere, dtu_like_rig, render_depth

#: the DTU depth interval (2.5 mm x 1.06), the unit of the accuracy bounds
INTERVAL = 2.65
SPHERE_CENTRE, SPHERE_RADIUS = torch.tensor([0.0, 0.0, 0.0], dtype=torch.float64), 60.0
PLANE_POINT, PLANE_NORMAL = torch.tensor([0.0, 0.0, 120.0], dtype=torch.float64), torch.tensor([0.0, 0.0, -1.0])


def primitives():
    return [Sphere(SPHERE_CENTRE, SPHERE_RADIUS), Plane(PLANE_POINT, PLANE_NORMAL)]


def surface_distance(points: torch.Tensor) -> torch.Tensor:
    """Exact distance ``(N,)`` of world points to the scene's surfaces (sphere or plane, the nearer)."""
    p = points.double()
    sphere = ((p - SPHERE_CENTRE).norm(dim=-1) - SPHERE_RADIUS).abs()
    plane = ((p - PLANE_POINT) @ PLANE_NORMAL.double()).abs()
    return torch.minimum(sphere, plane)


def rig_views(num_views: int = 5, height: int = 96, width: int = 128, seed: int = 3):
    """Exact depth maps of the scene as :class:`FusionView` items (confidence 1, random colours)."""
    K, E = dtu_like_rig(num_views, height, width, seed=seed)
    depth, _ = render_depth(primitives(), K, E, height, width)
    gen = torch.Generator().manual_seed(seed)
    images = torch.rand(num_views, 3, height, width, generator=gen)
    return [
        FusionView(depth[v], torch.ones(height, width), images[v], K[v].float(), E[v].float()) for v in range(num_views)
    ]


def kept_pixels(points: torch.Tensor, view: FusionView) -> torch.Tensor:
    """``(H, W)`` bool: the reference pixels whose fused points are ``points`` (they lie on their rays)."""
    uv, _ = project_points(points[None].double(), view.intrinsics[None].double(), view.extrinsics[None].double())
    pixel = uv[0].round().long()
    assert pixel.numel() == 0 or float((uv[0] - pixel).abs().max()) < 1e-3
    mask = torch.zeros(view.depth.shape, dtype=torch.bool)
    mask[pixel[:, 1], pixel[:, 0]] = True
    return mask


def all_pairs(num_views: int):
    return [[j for j in range(num_views) if j != i] for i in range(num_views)]
