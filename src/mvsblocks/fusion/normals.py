"""Normals of a depth map from the gradients of its back-projected point map.

Convention:
    Depth is camera z (``0``/non-finite: none), ``K (3, 3)`` with integer pixel centres, extrinsics
    world→camera ``(4, 4)``. Normals are world-frame unit vectors oriented towards the camera.
"""

from __future__ import annotations

import torch

from mvsblocks.geometry import depth_to_points
from mvsblocks.validation import check_shape

__all__ = ["depth_normals"]


def _shifted(x: torch.Tensor, step: int, dim: int) -> torch.Tensor:
    """``x`` moved by ``step`` (±1) along ``dim``, zero-padded (``out[i] = x[i + step]``)."""
    out = torch.zeros_like(x)
    size = x.shape[dim]
    if step > 0:
        out.narrow(dim, 0, size - 1).copy_(x.narrow(dim, 1, size - 1))
    else:
        out.narrow(dim, 1, size - 1).copy_(x.narrow(dim, 0, size - 1))
    return out


def _difference(points: torch.Tensor, valid: torch.Tensor, dim: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Central difference along ``dim`` where both neighbours are valid, else one-sided; and where defined."""
    forward_ok = valid & _shifted(valid, 1, dim)
    backward_ok = valid & _shifted(valid, -1, dim)
    forward = _shifted(points, 1, dim) - points
    backward = points - _shifted(points, -1, dim)
    one_sided = torch.where(forward_ok[..., None], forward, backward)
    both = (forward_ok & backward_ok)[..., None]
    return torch.where(both, (forward + backward) / 2, one_sided), forward_ok | backward_ok


def depth_normals(
    depth: torch.Tensor, valid: torch.Tensor, intrinsics: torch.Tensor, extrinsics: torch.Tensor
) -> torch.Tensor:
    """World unit normals ``(H, W, 3)`` of the surface seen in a depth map.

    The normal is ``∂X/∂v × ∂X/∂u`` of the world point map ``X`` (central differences between valid
    neighbours, one-sided at the edge of the valid region), flipped to face the camera. Pixels with no
    valid neighbour in a direction get the unit vector towards the camera centre.

    Args:
        depth: ``(H, W)`` depth.
        valid: ``(H, W)`` bool pixels to use.
        intrinsics: ``K (3, 3)``.
        extrinsics: world→camera ``(4, 4)``.

    Returns:
        ``(H, W, 3)`` in ``depth``'s dtype.

    Convention:
        See the module docstring.

    Example:
        >>> K = torch.tensor([[10.0, 0, 2], [0, 10, 2], [0, 0, 1]])
        >>> depth_normals(torch.full((5, 5), 3.0), torch.ones(5, 5, dtype=torch.bool), K, torch.eye(4))[2, 2]
        tensor([ 0.,  0., -1.])
    """
    check_shape(depth, "depth", ["H", "W"])
    check_shape(valid, "valid", [str(s) for s in depth.shape])
    valid = valid & torch.isfinite(depth) & (depth > 0)
    safe = torch.where(valid, depth, torch.ones_like(depth))
    K, E = (m.to(device=depth.device, dtype=depth.dtype) for m in (intrinsics, extrinsics))
    points = depth_to_points(safe[None], K[None], E[None])[0]
    du, ok_u = _difference(points, valid, 1)
    dv, ok_v = _difference(points, valid, 0)
    normal = torch.linalg.cross(dv, du, dim=-1)
    centre = -(E[:3, :3].T @ E[:3, 3])
    to_camera = centre - points
    length = normal.norm(dim=-1, keepdim=True)
    usable = (ok_u & ok_v)[..., None] & (length > 0)
    normal = torch.where(usable, normal, to_camera)
    flip = (normal * to_camera).sum(-1, keepdim=True) < 0
    normal = torch.where(flip, -normal, normal)
    return normal / normal.norm(dim=-1, keepdim=True).clamp_min(torch.finfo(depth.dtype).tiny)
