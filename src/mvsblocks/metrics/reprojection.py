"""Scale-free depth errors: tolerances of one pixel of reprojection, and bad-pixel rates against them.

A fixed depth threshold in mm means something different at 0.5 m and at 20 m, and for a 5 cm and a
50 cm baseline. The tolerance used here is physical instead: :func:`reprojection_tolerance` is the
depth error that moves the reference pixel's match by ``pixels`` pixels in the source view where depth
moves it fastest, i.e. one pixel of disparity for a rectified stereo pair (``z² / (f b)``). The bad-pixel
rate at ``k`` pixels is then the stereo benchmarks' "bad-k" rate, for any rig.

Conventions: as :mod:`~mvsblocks.metrics.depth` — valid pixels are masked, finite, ``> 0`` ground
truth; a non-finite prediction is bad at every threshold and makes the means ``+inf``; no valid pixel
gives NaN (undefined, not perfect) and ``count = 0``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import torch

from mvsblocks.losses.numerics import valid_depth_mask
from mvsblocks.validation import check_shape

__all__ = ["ToleranceErrors", "reprojection_tolerance", "tolerance_errors", "tolerance_ms"]


def reprojection_tolerance(
    depth: torch.Tensor,
    intrinsics: torch.Tensor,
    extrinsics: torch.Tensor,
    pixels: float = 1.0,
    *,
    seen_only: bool = False,
) -> torch.Tensor:
    """Depth tolerance ``(H, W)`` (scene units) of ``pixels`` pixels of reprojection in the best source view.

    Args:
        depth: ``(H, W)`` reference depth (ground truth), camera z.
        intrinsics: ``K (V, 3, 3)`` at the depth map's resolution, view 0 the reference.
        extrinsics: world→camera ``(V, 4, 4)``.
        pixels: the reprojection distance.
        seen_only: count a source view only where the point projects inside its image (of the depth
            map's size ``H × W``), so that a point no source sees gets ``inf``, not the tolerance of a
            view it falls outside of (a training loss's unit; the panel's metric counts every view).

    Returns:
        ``(H, W)`` float64: ``pixels / max_v |d p_v / d z|``; ``inf`` where no (seeing) source view moves
        (e.g. a point on the baseline) or the depth is not positive.

    Example:
        >>> from mvsblocks.synthetic import horizontal_rig
        >>> K, E = horizontal_rig(2, 4, 6, focal=100.0, baseline=10.0)
        >>> tol = reprojection_tolerance(torch.full((4, 6), 500.0), K, E)
        >>> round(float(tol[0, 0]), 3)  # z² / (f b) = 500² / 1000
        250.0
    """
    check_shape(depth, "depth", ["H", "W"])
    check_shape(intrinsics, "intrinsics", ["V", "3", "3"])
    check_shape(extrinsics, "extrinsics", [str(intrinsics.shape[0]), "4", "4"])
    if intrinsics.shape[0] < 2:
        raise ValueError("`intrinsics` must hold the reference and at least one source view (V >= 2)")
    height, width = depth.shape
    K, E = intrinsics.double(), extrinsics.double()
    v, u = torch.meshgrid(
        torch.arange(height, dtype=torch.float64), torch.arange(width, dtype=torch.float64), indexing="ij"
    )
    rays = torch.stack([u, v, torch.ones_like(u)], dim=-1) @ torch.linalg.inv(K[0]).T  # (H, W, 3), z = 1
    z = depth.double()
    point = rays * z[..., None]
    world_from_ref = torch.linalg.inv(E[0])
    rates = []
    for view in range(1, K.shape[0]):
        to_source = E[view] @ world_from_ref
        x, y, w = (point @ to_source[:3, :3].T + to_source[:3, 3]).unbind(-1)
        dx, dy, dw = (rays @ to_source[:3, :3].T).unbind(-1)  # d(camera point) / dz
        dxw, dyw = (dx * w - x * dw) / w.square(), (dy * w - y * dw) / w.square()  # d(x/w)/dz, d(y/w)/dz
        rate = torch.hypot(K[view, 0, 0] * dxw + K[view, 0, 1] * dyw, K[view, 1, 1] * dyw)
        counted = (w > 0) & _inside(K[view], x, y, w, height, width) if seen_only else w > 0
        rates.append(torch.where(counted, rate, torch.zeros_like(rate)))
    best = torch.stack(rates).amax(dim=0)
    tolerance = float(pixels) / best
    return torch.where((z > 0) & (best > 0), tolerance, torch.full_like(tolerance, float("inf")))


def _inside(
    K: torch.Tensor, x: torch.Tensor, y: torch.Tensor, w: torch.Tensor, height: int, width: int
) -> torch.Tensor:
    """Where camera points ``(x, y, w)`` (``w > 0``) project inside a ``height × width`` image of ``K``."""
    safe_w = torch.where(w > 0, w, torch.ones_like(w))
    u = (K[0, 0] * x + K[0, 1] * y) / safe_w + K[0, 2]
    v = K[1, 1] * y / safe_w + K[1, 2]
    return (u >= -0.5) & (u <= width - 0.5) & (v >= -0.5) & (v <= height - 0.5)


def tolerance_ms(
    depth_ms: Mapping[str, torch.Tensor], proj_ms: Mapping[str, torch.Tensor], pixels: float = 1.0
) -> dict[str, torch.Tensor]:
    """Per-stage :func:`reprojection_tolerance` (``seen_only``) of a CasMVSNet batch, in each stage's pixels.

    The unit of a loss measured in pixels of reprojection: ``masked_smooth_l1(..., scale=tol)`` and
    ``MultiStageDepthLoss(...)(outputs, depth_ms, mask_ms, scale_ms=tolerance_ms(depth_ms, proj_ms))``.

    Args:
        depth_ms: ``{"stageN": (B, H, W)}`` ground-truth depth (``<= 0`` or non-finite where unknown).
        proj_ms: ``{"stageN": (B, V, 2, 4, 4)}`` CasMVSNet projection matrices at each stage's resolution
            (``[:, :, 0]`` world→camera, ``[:, :, 1, :3, :3]`` the intrinsics), view 0 the reference.
        pixels: the reprojection distance of one unit.

    Returns:
        ``{"stageN": (B, H, W)}`` in ``depth_ms``'s dtype, without a graph; ``inf`` where the depth is
        unknown, or no source view sees the point (it projects outside every source image) or moves.

    Example:
        >>> from mvsblocks.synthetic import horizontal_rig
        >>> K, E = horizontal_rig(2, 4, 6, focal=100.0, baseline=10.0)
        >>> proj = torch.stack([E, torch.eye(4).repeat(2, 1, 1)], dim=1)
        >>> proj[:, 1, :3, :3] = K
        >>> tol = tolerance_ms({"stage1": torch.full((1, 4, 6), 500.0)}, {"stage1": proj[None]})
        >>> float(tol["stage1"][0, 0, 5]), float(tol["stage1"][0, 0, 0])  # z² / (f b); u = 0 - 2 px is outside
        (250.0, inf)
    """
    out = {}
    for stage, depth in depth_ms.items():
        if stage not in proj_ms:
            raise KeyError(f"`proj_ms` has no entry {stage!r} for the depth stage {stage!r}; it has {sorted(proj_ms)}")
        check_shape(depth, f"depth_ms[{stage!r}]", ["B", "H", "W"])
        proj = proj_ms[stage]
        check_shape(proj, f"proj_ms[{stage!r}]", [str(depth.shape[0]), "V", "2", "4", "4"])
        with torch.no_grad():
            maps = [
                reprojection_tolerance(d.detach(), p[:, 1, :3, :3], p[:, 0], pixels, seen_only=True)
                for d, p in zip(depth, proj.detach())
            ]
        out[stage] = torch.stack(maps).to(depth.dtype)
    return out


class ToleranceErrors(NamedTuple):
    """Errors against a per-pixel tolerance (see the module's conventions).

    Attributes:
        relative_mae: mean ``|d - gt| / gt`` (NaN without a valid pixel, as every field here).
        mae: mean ``|d - gt|`` (scene units).
        bad: fraction of valid pixels with ``|d - gt| > k · tolerance`` for each ``k`` in ``multiples``.
        multiples: the multiples.
        count: valid pixels.
    """

    relative_mae: float
    mae: float
    bad: tuple[float, ...]
    multiples: tuple[float, ...]
    count: int


def tolerance_errors(
    depth: torch.Tensor,
    target: torch.Tensor,
    mask: torch.Tensor,
    tolerance: torch.Tensor,
    multiples: Sequence[float] = (1.0, 2.0),
) -> ToleranceErrors:
    """Relative MAE, MAE and bad-pixel rates of ``depth`` against ``target`` at ``k · tolerance``.

    Args:
        depth: predicted depth, any shape.
        target: ground truth, the same shape.
        mask: bool valid pixels, the same shape.
        tolerance: per-pixel tolerance, the same shape (e.g. :func:`reprojection_tolerance`).
        multiples: the ``k`` of the bad-pixel rates.

    Example:
        >>> gt = torch.full((2, 2), 100.0)
        >>> e = tolerance_errors(gt + torch.tensor([[0.0, 1.0], [3.0, 0.5]]), gt, gt > 0, torch.ones(2, 2))
        >>> e.bad, round(e.mae, 3)
        ((0.25, 0.25), 1.125)
    """
    for name, tensor in (("target", target), ("mask", mask), ("tolerance", tolerance)):
        if tensor.shape != depth.shape:
            raise ValueError(f"`{name}` must have the shape of `depth` {tuple(depth.shape)}, got {tuple(tensor.shape)}")
    multiples = tuple(float(k) for k in multiples)
    if not multiples or any(not k > 0 for k in multiples):
        raise ValueError(f"`multiples` must be positive numbers, got {multiples!r}")
    valid = valid_depth_mask(target, mask.bool())
    count = int(valid.sum())
    if count == 0:
        return ToleranceErrors(math.nan, math.nan, tuple(math.nan for _ in multiples), multiples, 0)
    pred, gt, tol = depth[valid].double(), target[valid].double(), tolerance[valid].double()
    error = torch.where(torch.isfinite(pred), (pred - gt).abs(), torch.full_like(pred, float("inf")))
    bad = tuple(float((~(error <= k * tol)).double().mean()) for k in multiples)
    return ToleranceErrors(float((error / gt).mean()), float(error.mean()), bad, multiples, count)
