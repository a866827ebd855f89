"""Camera rigs for synthetic scenes: a rectified horizontal rig and a DTU-like spherical cap.

Convention:
    - Returns ``(K (V, 3, 3), E (V, 4, 4))`` float64: identical pinhole intrinsics (no skew, principal
      point at the image centre ``((W - 1) / 2, (H - 1) / 2)`` since pixel centres are integers) and
      world→camera extrinsics with OpenCV axes (+x right, +y down, +z forward). View 0 is the reference.
    - Scene units are mm. DTU at 640×512 has ``fx ≈ 1446`` (``≈ 2.26 W``) with the object ~650 mm away.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Optional

import torch

from mvsblocks.synthetic.primitives import Vector, as_vector
from mvsblocks.validation import check_positive_int

__all__ = ["DTU_FOCAL_PER_WIDTH", "dtu_like_rig", "horizontal_rig", "look_at", "pinhole_intrinsics"]

DTU_FOCAL_PER_WIDTH = 1446.0 / 640.0  # DTU's focal length in pixels per image-width pixel


def _check_positive(value: float, name: str) -> float:
    if not float(value) > 0:
        raise ValueError(f"`{name}` must be > 0, got {value!r}")
    return float(value)


def pinhole_intrinsics(height: int, width: int, focal: float) -> torch.Tensor:
    """``K (3, 3)`` float64 with ``fx = fy = focal`` and the principal point at ``((W-1)/2, (H-1)/2)``.

    Example:
        >>> pinhole_intrinsics(4, 6, 10.0)[0].tolist()
        [10.0, 0.0, 2.5]
    """
    check_positive_int(height, "height")
    check_positive_int(width, "width")
    focal = _check_positive(focal, "focal")
    return torch.tensor(
        [[focal, 0.0, (width - 1) / 2.0], [0.0, focal, (height - 1) / 2.0], [0.0, 0.0, 1.0]],
        dtype=torch.float64,
    )


def look_at(center: Vector, target: Vector, down: Vector = (0.0, 1.0, 0.0)) -> torch.Tensor:
    """World→camera ``(4, 4)`` of a camera at ``center``: +z looks at ``target``, +y is near ``down``.

    Example:
        >>> E = look_at((0, 0, -650.0), (0, 0, 0))
        >>> E[:3, :3].equal(torch.eye(3, dtype=torch.float64)), E[2, 3].item()
        (True, 650.0)
    """
    center_t, target_t, down_t = (
        as_vector(center, "center"),
        as_vector(target, "target"),
        as_vector(down, "down"),
    )
    forward = target_t - center_t
    if float(forward.norm()) < 1e-9:
        raise ValueError("`center` and `target` must differ")
    z = forward / forward.norm()
    x = torch.linalg.cross(down_t, z)
    if float(x.norm()) < 1e-9:
        raise ValueError("`down` must not be parallel to the viewing direction `target - center`")
    x = x / x.norm()
    y = torch.linalg.cross(z, x)
    extrinsics = torch.eye(4, dtype=torch.float64)
    extrinsics[:3, :3] = torch.stack([x, y, z], dim=0)
    extrinsics[:3, 3] = -extrinsics[:3, :3] @ center_t
    return extrinsics


def horizontal_rig(
    num_views: int, height: int, width: int, focal: float, baseline: float, distance: float = 0.0
) -> tuple[torch.Tensor, torch.Tensor]:
    """A rectified rig: view ``i`` sits at ``(i * baseline, 0, -distance)``, all looking along world +z.

    A fronto-parallel plane at camera depth ``z`` appears in view ``i`` shifted by exactly
    ``-i * focal * baseline / z`` pixels in ``u`` relative to the reference.

    Args:
        num_views: ``V >= 1``.
        height: ``H``.
        width: ``W``.
        focal: focal length in pixels.
        baseline: spacing of consecutive cameras along +x (scene units; may be negative, not zero
            when ``V > 1``).
        distance: the cameras sit on the plane ``z = -distance``, so world ``z = 0`` is at depth ``distance``.

    Returns:
        ``(K (V, 3, 3), E (V, 4, 4))`` float64.

    Convention:
        World axes equal the reference camera's axes (up to the ``-distance`` shift along z).

    Example:
        >>> K, E = horizontal_rig(2, 48, 64, focal=100.0, baseline=10.0)
        >>> E[1, 0, 3].item()  # world→camera translation of a camera at x = +10
        -10.0
    """
    check_positive_int(num_views, "num_views")
    if num_views > 1 and float(baseline) == 0.0:
        raise ValueError("`baseline` must be non-zero when `num_views` > 1")
    K = pinhole_intrinsics(height, width, focal).expand(num_views, 3, 3).clone()
    extrinsics = torch.eye(4, dtype=torch.float64).repeat(num_views, 1, 1)
    extrinsics[:, 0, 3] = -float(baseline) * torch.arange(num_views, dtype=torch.float64)
    extrinsics[:, 2, 3] = float(distance)
    return K, extrinsics


def _cap_offsets(
    num_sources: int, min_angle: float, max_angle: float, gen: torch.Generator
) -> list[tuple[float, float]]:
    """(polar, azimuth) angles in radians for the source views, azimuths spread around the reference."""
    start = float(torch.rand((), generator=gen, dtype=torch.float64)) * 2 * math.pi
    out = []
    for i in range(num_sources):
        jitter = (float(torch.rand((), generator=gen, dtype=torch.float64)) - 0.5) * math.pi / max(num_sources, 1)
        azimuth = start + 2 * math.pi * i / num_sources + jitter
        polar = min_angle + (max_angle - min_angle) * float(torch.rand((), generator=gen, dtype=torch.float64))
        out.append((math.radians(polar), azimuth))
    return out


def dtu_like_rig(
    num_views: int,
    height: int,
    width: int,
    distance: float = 650.0,
    focal: Optional[float] = None,
    *,
    min_angle: float = 5.0,
    max_angle: float = 15.0,
    target: Sequence[float] = (0.0, 0.0, 0.0),
    seed: int = 0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Cameras on a spherical cap of radius ``distance`` around ``target``, all looking at it.

    The reference (view 0) sits at ``target - distance * e_z`` and looks along world +z with world +y
    down, so its camera axes equal the world axes. Each source view is rotated about ``target`` by a
    polar angle drawn uniformly in ``[min_angle, max_angle]`` degrees (DTU's neighbouring views are
    ~5-15° apart), with azimuths spread evenly around the reference plus jitter.

    Args:
        num_views: ``V >= 1``.
        height: ``H``.
        width: ``W``.
        distance: camera-to-target distance (mm).
        focal: focal length in pixels; ``DTU_FOCAL_PER_WIDTH * width`` (DTU's field of view) if ``None``.
        min_angle: smallest polar angle of a source view, degrees.
        max_angle: largest polar angle of a source view, degrees.
        target: the point every camera looks at ``(3,)``.
        seed: random seed for the source placement.

    Returns:
        ``(K (V, 3, 3), E (V, 4, 4))`` float64.

    Convention:
        OpenCV axes; camera ``i`` has ``E_i = look_at(C_i, target)`` with ``down = +y``.

    Example:
        >>> K, E = dtu_like_rig(3, 64, 80, seed=1)
        >>> K.shape, E.shape
        (torch.Size([3, 3, 3]), torch.Size([3, 4, 4]))
    """
    check_positive_int(num_views, "num_views")
    distance = _check_positive(distance, "distance")
    if not 0.0 <= min_angle <= max_angle < 90.0:
        raise ValueError(f"need 0 <= `min_angle` <= `max_angle` < 90 degrees, got {min_angle!r}, {max_angle!r}")
    focal = DTU_FOCAL_PER_WIDTH * width if focal is None else focal
    K = pinhole_intrinsics(height, width, focal).expand(num_views, 3, 3).clone()
    target_t = as_vector(target, "target")
    gen = torch.Generator().manual_seed(int(seed))
    extrinsics = [look_at(target_t - torch.tensor([0.0, 0.0, distance], dtype=torch.float64), target_t)]
    for polar, azimuth in _cap_offsets(num_views - 1, min_angle, max_angle, gen):
        offset = torch.tensor(
            [math.sin(polar) * math.cos(azimuth), math.sin(polar) * math.sin(azimuth), -math.cos(polar)],
            dtype=torch.float64,
        )
        extrinsics.append(look_at(target_t + distance * offset, target_t))
    return K, torch.stack(extrinsics, dim=0)
