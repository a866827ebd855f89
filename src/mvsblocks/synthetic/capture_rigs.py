"""Capture rigs of real photo sets, expressed in the reference camera's frame.

Kinds (:data:`RIG_KINDS`):

- ``stereo``: rectified cameras on a horizontal line, all looking along +z (two-view stereo for ``V = 2``);
- ``arc``: a DTU-like spherical cap around a target, every camera looking at it;
- ``line``: a hand-held sweep, cameras spread along x (and a little y), verged on the target or parallel;
- ``forward``: forward/backward motion along the optical axis with small sideways jitter;
- ``orbit``: a turntable-like horizontal circle around the target (held out from training, see
  :data:`TRAIN_RIGS`).

Convention:
    Returns ``(K (V, 3, 3), E (V, 4, 4))`` float64 with ``E[0] = I``: world coordinates are the reference
    camera's (OpenCV axes, +z forward, +y down), the target sits at ``(0, 0, distance)``. Every camera
    shares ``K`` (principal point at the image centre). ``spread`` is the rig's size: the baseline over
    the target distance for ``stereo``, ``line`` and ``forward``, the largest angle (degrees) for ``arc``
    and ``orbit``.
"""

from __future__ import annotations

import math

import torch

from mvsblocks.synthetic.draws import uniform
from mvsblocks.synthetic.rigs import dtu_like_rig, horizontal_rig, look_at, pinhole_intrinsics
from mvsblocks.validation import check_choice, check_positive_int

__all__ = ["HELDOUT_RIGS", "RIG_KINDS", "TRAIN_RIGS", "capture_rig"]

RIG_KINDS = ("stereo", "arc", "line", "forward", "orbit")
TRAIN_RIGS = ("stereo", "arc", "line", "forward")
HELDOUT_RIGS = ("orbit",)


def _rebase(extrinsics: torch.Tensor) -> torch.Tensor:
    """World→camera matrices re-expressed so that view 0 is the identity."""
    return extrinsics @ torch.linalg.inv(extrinsics[0])


def _small_rotation(gen: torch.Generator, max_degrees: float) -> torch.Tensor:
    axis = torch.nn.functional.normalize(torch.randn(3, generator=gen, dtype=torch.float64), dim=0)
    angle = math.radians(uniform(gen, 0.0, max_degrees))
    skew = torch.tensor(
        [[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]], dtype=torch.float64
    )
    return torch.eye(3, dtype=torch.float64) + math.sin(angle) * skew + (1 - math.cos(angle)) * skew @ skew


def _posed(centres: list[torch.Tensor], rotations: list[torch.Tensor]) -> torch.Tensor:
    out = []
    for centre, rotation in zip(centres, rotations):
        extrinsic = torch.eye(4, dtype=torch.float64)
        extrinsic[:3, :3] = rotation
        extrinsic[:3, 3] = -rotation @ centre
        out.append(extrinsic)
    return torch.stack(out)


def _line(num_views: int, distance: float, spread: float, gen: torch.Generator) -> torch.Tensor:
    target = torch.tensor([0.0, 0.0, distance], dtype=torch.float64)
    verged = uniform(gen, 0, 1) < 0.6
    centres, rotations = [torch.zeros(3, dtype=torch.float64)], [torch.eye(3, dtype=torch.float64)]
    for i in range(1, num_views):
        side = (-1) ** i * math.ceil(i / 2) / math.ceil((num_views - 1) / 2) * spread * distance
        centre = torch.tensor([side, uniform(gen, -0.1, 0.1) * spread * distance, 0.0], dtype=torch.float64)
        rotation = look_at(centre, target)[:3, :3] if verged else _small_rotation(gen, 2.0)
        centres.append(centre)
        rotations.append(rotation)
    return _posed(centres, rotations)


def _forward(num_views: int, distance: float, spread: float, gen: torch.Generator) -> torch.Tensor:
    centres, rotations = [torch.zeros(3, dtype=torch.float64)], [torch.eye(3, dtype=torch.float64)]
    for i in range(1, num_views):
        step = (-1) ** i * math.ceil(i / 2) / math.ceil((num_views - 1) / 2) * spread * distance
        jitter = torch.tensor([uniform(gen, -0.2, 0.2), uniform(gen, -0.2, 0.2), 1.0], dtype=torch.float64)
        centres.append(step * jitter)
        rotations.append(_small_rotation(gen, 2.0))
    return _posed(centres, rotations)


def _orbit(num_views: int, distance: float, spread: float, gen: torch.Generator) -> torch.Tensor:
    """Cameras on a circle of radius ``distance`` around the target, yaws alternating up to ``spread``."""
    target = torch.tensor([0.0, 0.0, distance], dtype=torch.float64)
    elevation = math.radians(uniform(gen, -5.0, 5.0))  # one tilt of the circle's plane for the whole rig
    extrinsics = [torch.eye(4, dtype=torch.float64)]
    for i in range(1, num_views):
        yaw = (-1) ** i * math.ceil(i / 2) / math.ceil((num_views - 1) / 2) * math.radians(spread)
        # the circle through the reference, its plane turned by `elevation` about the target→reference axis
        offset = [math.sin(yaw) * math.cos(elevation), math.sin(yaw) * math.sin(elevation), -math.cos(yaw)]
        centre = target + distance * torch.tensor(offset, dtype=torch.float64)
        extrinsics.append(look_at(centre, target))
    return torch.stack(extrinsics)


def capture_rig(
    kind: str,
    num_views: int,
    height: int,
    width: int,
    focal: float,
    distance: float,
    spread: float,
    gen: torch.Generator,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Cameras of one rig ``kind`` (see the module docstring), deterministic in ``gen``.

    Args:
        kind: one of :data:`RIG_KINDS`.
        num_views: ``V >= 2``.
        height: ``H``.
        width: ``W``.
        focal: focal length in pixels.
        distance: depth of the target the rig looks at (scene units).
        spread: baseline / distance (``stereo``, ``line``, ``forward``) or the largest angle in degrees
            (``arc``, ``orbit``).
        gen: the random generator.

    Returns:
        ``(K (V, 3, 3), E (V, 4, 4))`` float64 with ``E[0] = I``.

    Example:
        >>> K, E = capture_rig("stereo", 2, 64, 96, 80.0, 1000.0, 0.1, torch.Generator().manual_seed(0))
        >>> E[1, 0, 3].item(), bool(E[0].equal(torch.eye(4, dtype=torch.float64)))
        (-100.0, True)
    """
    check_choice(kind, "kind", RIG_KINDS)
    check_positive_int(num_views, "num_views", 2)
    if not (focal > 0 and distance > 0 and spread > 0):
        raise ValueError(f"`focal`, `distance` and `spread` must be > 0, got {focal!r}, {distance!r}, {spread!r}")
    K = pinhole_intrinsics(height, width, focal).expand(num_views, 3, 3).clone()
    if kind == "stereo":
        return horizontal_rig(num_views, height, width, focal, spread * distance)
    if kind == "arc":
        low = min(spread * 0.35, spread)
        seed = int(torch.randint(0, 2**31 - 1, (), generator=gen))
        _, extrinsics = dtu_like_rig(
            num_views, height, width, distance, focal, min_angle=low, max_angle=spread, seed=seed
        )
        return K, _rebase(extrinsics)
    build = {"line": _line, "forward": _forward, "orbit": _orbit}[kind]
    return K, _rebase(build(num_views, distance, spread, gen))
