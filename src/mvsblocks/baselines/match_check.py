"""How well a given depth map matches the source views, against the rest of the sweep: a classical check.

:func:`match_confidence` scores any depth map (a network's, for instance) with the plane sweep's own
evidence: the aggregated matching cost at the pixel's depth, ``c(d)``, against the mean aggregated cost
over ``P`` planes spread uniformly in inverse depth over the range, ``c̄``:

    confidence = clamp(1 − c(d) / c̄, 0, 1)

This is the confidence of :func:`~mvsblocks.baselines.classical_plane_sweep` (``1 − c_best / c_mean``)
evaluated at the given depth instead of the sweep's winner. A pixel whose depth matches much better than a
typical depth of the range scores near 1. A pixel in a texture-less or noisy patch, where every depth
matches about as well, or whose depth is wrong, scores near 0. The costs are census Hamming distances
(:func:`~mvsblocks.baselines.matching_cost_volume`) averaged over a ``(2r + 1)²`` box; samples that fall
outside a source view are left out of the box and of the mean (0 where the depth itself is unseen or
fewer than 2 planes are seen).

Convention:
    ``images (B, V, C, H, W)`` with view 0 the reference, ``proj (B, V, 4, 4)`` at the images'
    resolution, ``depth (B, H, W)`` (camera z, ``> 0``), ``near``/``far`` ``(B,)`` the range to compare with.
"""

from __future__ import annotations

import torch

from mvsblocks.baselines.filters import masked_box_filter
from mvsblocks.baselines.sweep_costs import prepare_matching, validate_matching_inputs
from mvsblocks.ranges import uniform_hypotheses
from mvsblocks.validation import check_shape

__all__ = ["match_confidence"]


def match_confidence(
    images: torch.Tensor,
    proj: torch.Tensor,
    depth: torch.Tensor,
    near: torch.Tensor,
    far: torch.Tensor,
    num_planes: int = 16,
    radius: int = 4,
    window: int = 5,
) -> torch.Tensor:
    """``(B, H, W)`` in ``[0, 1]``: ``1 − c(depth) / mean over planes of c`` (see the module).

    Args:
        images: ``(B, V, C, H, W)``, ``V >= 2``.
        proj: ``(B, V, 4, 4)`` projection matrices ``pad(K) @ E`` at the images' resolution.
        depth: ``(B, H, W)`` the depth to score (non-positive or non-finite pixels score 0).
        near: ``(B,)`` the range's near bound (``> 0``).
        far: ``(B,)`` its far bound (``> near``).
        num_planes: ``P >= 2`` planes the mean cost is taken over.
        radius: ``r >= 0`` of the cost aggregation box.
        window: odd side of the census window (``>= 3``).

    Returns:
        ``(B, H, W)`` float32 (float64 for float64 images), no gradient.

    Example:
        >>> from mvsblocks.synthetic import horizontal_rig, render_plane_views
        >>> from mvsblocks.geometry import projection_matrices
        >>> K, E = horizontal_rig(3, 32, 48, focal=40.0, baseline=2.0)
        >>> views = render_plane_views(K, E, 32, 48, torch.tensor([0, 0, 20.0]), torch.tensor([0, 0, 1.0]))
        >>> proj = projection_matrices(K, E).float()[None]
        >>> near, far = torch.tensor([10.0]), torch.tensor([40.0])
        >>> right = match_confidence(views.images[None], proj, torch.full((1, 32, 48), 20.0), near, far)
        >>> wrong = match_confidence(views.images[None], proj, torch.full((1, 32, 48), 13.0), near, far)
        >>> bool(right[..., 8:].mean() > 0.5 > wrong[..., 8:].mean())
        True
    """
    check_shape(images, "images", ["B", "V", "C", "H", "W"])
    B, _, _, H, W = images.shape
    check_shape(depth, "depth", [str(B), str(H), str(W)])
    check_shape(near, "near", [str(B)])
    check_shape(far, "far", [str(B)])
    if num_planes < 2:
        raise ValueError(f"`num_planes` must be >= 2, got {num_planes}")
    if radius < 0:
        raise ValueError(f"`radius` must be >= 0, got {radius}")
    with torch.no_grad():
        dtype = torch.float64 if images.dtype == torch.float64 else torch.float32
        near, far = near.to(dtype), far.to(dtype)
        if not bool(((near > 0) & (far > near)).all()):
            raise ValueError(f"`near` and `far` must satisfy 0 < near < far, got {near.tolist()} and {far.tolist()}")
        valid = torch.isfinite(depth) & (depth > 0)
        at = torch.where(valid, depth.to(dtype), near[:, None, None].expand(B, H, W))
        planes = uniform_hypotheses(near, far, num_planes, inverse=True)[:, :, None, None].expand(B, num_planes, H, W)
        hypotheses = torch.cat([at[:, None], planes], dim=1)
        validate_matching_inputs(images, proj, hypotheses, "census", window)
        cost, seen = prepare_matching(images.to(dtype), proj.to(dtype), "census", window, True).costs(hypotheses)
        weights = seen.to(dtype)
        cost = masked_box_filter(cost, weights, radius)  # unseen samples neither count nor spread
        count = weights[:, 1:].sum(dim=1)
        mean = (cost[:, 1:] * weights[:, 1:]).sum(dim=1) / count.clamp_min(1.0)
        ok = valid & seen[:, 0] & (count >= 2) & (mean > 0)
        ratio = cost[:, 0] / torch.where(ok, mean, torch.ones_like(mean))
        return torch.where(ok, 1.0 - ratio, torch.zeros_like(ratio)).clamp(0.0, 1.0)
