"""One synthetic MVS sample: a random scene seen by a DTU-like rig, with exact multi-stage ground truth.

Convention:
    - Full-resolution cameras ``K (V, 3, 3)``, world→camera ``E (V, 4, 4)`` (float32), view 0 is the
      reference, scene units mm.
    - Stages: ``stage1`` = image/4, ``stage2`` = image/2, ``stage3`` = full. Stage intrinsics are
      ``scale_intrinsics(K, s, mode="stride")`` (pixel ``i`` is full-resolution pixel ``i / s``) and
      the stage depth is ray cast **exactly** with them, so
      ``depth_ms["stage1"] == depth_ms["stage3"][::4, ::4]``.
    - ``depth_values = depth_min + arange(D) * interval`` (the CasMVSNet/DTU layout).
"""

from __future__ import annotations

import logging
from typing import NamedTuple, Optional

import torch

from mvsblocks.geometry import depth_to_points, scale_intrinsics
from mvsblocks.synthetic.render import DEFAULT_WAVELENGTH_PX, render_depth, render_scene
from mvsblocks.synthetic.rigs import DTU_FOCAL_PER_WIDTH, dtu_like_rig
from mvsblocks.synthetic.scene import Difficulty, Scene, random_scene
from mvsblocks.validation import check_positive_int

__all__ = [
    "STAGE_SCALES",
    "SyntheticSample",
    "check_image_size",
    "covering_depth_values",
    "make_sample",
]

logger = logging.getLogger(__name__)

STAGE_SCALES = {"stage1": 0.25, "stage2": 0.5, "stage3": 1.0}
_BACKDROP_DISTANCE = 180.0  # mm behind the target (see random_scene)


class SyntheticSample(NamedTuple):
    """A rendered sample with exact ground truth.

    Attributes:
        images: ``(V, 3, H, W)`` float32 in ``[0, 1]``.
        intrinsics: ``K (V, 3, 3)`` float32 at full resolution.
        extrinsics: world→camera ``(V, 4, 4)`` float32.
        depth_ms: ``{"stage1": (H/4, W/4), "stage2": (H/2, W/2), "stage3": (H, W)}`` float32 exact camera-z
            depth of the **reference** view (0 where nothing is hit).
        mask_ms: the matching bool hit masks.
        depth_values: ``(D,)`` float32 hypotheses ``depth_min + arange(D) * interval``.
        points: ``(N, 3)`` float32 dense ground-truth surface points: the union over all views of the
            back-projected exact full-resolution depth (masked pixels only), optionally subsampled.
        scene: the :class:`Scene` that was rendered.
    """

    images: torch.Tensor
    intrinsics: torch.Tensor
    extrinsics: torch.Tensor
    depth_ms: dict[str, torch.Tensor]
    mask_ms: dict[str, torch.Tensor]
    depth_values: torch.Tensor
    points: torch.Tensor
    scene: Scene


def check_image_size(height: int, width: int, multiple: int = 32) -> None:
    """Raise ``ValueError`` unless ``height`` and ``width`` are positive multiples of ``multiple``."""
    for name, value in (("height", height), ("width", width)):
        check_positive_int(value, name)
        if value % multiple:
            raise ValueError(f"`{name}` must be a multiple of {multiple} (3 stages of a /32 U-Net), got {value}")


def covering_depth_values(
    depth: torch.Tensor,
    mask: torch.Tensor,
    num_depth: int,
    depth_interval: Optional[float] = None,
    margin: float = 0.05,
    depth_min: Optional[float] = None,
) -> torch.Tensor:
    """Hypotheses ``depth_min + arange(D) * interval`` covering the masked depth with a margin.

    Args:
        depth: ``(H, W)`` depth map.
        mask: ``(H, W)`` bool valid pixels (at least one).
        num_depth: ``D >= 2``.
        depth_interval: plane spacing; if ``None`` it is chosen so that ``D`` planes span
            ``[min - m, max + m]`` with ``m = margin * (max - min)``. If given, the range starts at
            ``min - m`` and a warning is logged when it does not reach ``max``.
        margin: relative margin on each side.
        depth_min: fixed first plane (e.g. DTU's 425 mm with ``depth_interval=2.65``) instead of
            ``min - m``; a warning is logged when it lies above the nearest depth.

    Returns:
        ``(D,)`` float32.

    Example:
        >>> depth = torch.tensor([[500.0, 700.0]])
        >>> covering_depth_values(depth, depth > 0, 5, margin=0.0)
        tensor([500., 550., 600., 650., 700.])
    """
    check_positive_int(num_depth, "num_depth", minimum=2)
    if not margin >= 0:
        raise ValueError(f"`margin` must be >= 0, got {margin!r}")
    if not bool(mask.any()):
        raise ValueError("`mask` must select at least one pixel to place depth_values")
    valid = depth[mask].double()
    low, high = float(valid.min()), float(valid.max())
    pad = margin * (high - low)
    start = max(low - pad, 1e-3) if depth_min is None else float(depth_min)
    if not start > 0:
        raise ValueError(f"`depth_min` must be > 0, got {depth_min!r}")
    if start > low:
        logger.warning("depth_values start at %.1f, beyond the nearest depth %.1f", start, low)
    if depth_interval is None:
        interval = max(high + pad - start, 1e-3) / (num_depth - 1)
    else:
        if not depth_interval > 0:
            raise ValueError(f"`depth_interval` must be > 0, got {depth_interval!r}")
        interval = float(depth_interval)
        if start + (num_depth - 1) * interval < high:
            logger.warning(
                "depth_values [%.1f, %.1f] do not reach the farthest depth %.1f",
                start,
                start + (num_depth - 1) * interval,
                high,
            )
    return (start + torch.arange(num_depth, dtype=torch.float64) * interval).to(torch.float32)


def _surface_points(
    rendered_depth: torch.Tensor,
    mask: torch.Tensor,
    intrinsics: torch.Tensor,
    extrinsics: torch.Tensor,
    max_points: Optional[int],
    gen: torch.Generator,
) -> torch.Tensor:
    points = depth_to_points(rendered_depth, intrinsics, extrinsics)[mask]
    if max_points is not None and points.shape[0] > max_points:
        points = points[torch.randperm(points.shape[0], generator=gen)[:max_points]]
    return points.contiguous()


def make_sample(
    seed: int,
    num_views: int = 3,
    height: int = 512,
    width: int = 640,
    num_depth: int = 192,
    *,
    difficulty: Optional[Difficulty] = None,
    depth_interval: Optional[float] = None,
    depth_margin: float = 0.05,
    depth_min: Optional[float] = None,
    distance: float = 650.0,
    min_angle: float = 5.0,
    max_angle: float = 15.0,
    shading: str = "lambertian",
    wavelength_px: float = DEFAULT_WAVELENGTH_PX,
    with_points: bool = True,
    max_points: Optional[int] = None,
) -> SyntheticSample:
    """A random scene seen by a DTU-like rig, with exact multi-stage ground truth; deterministic in ``seed``.

    Args:
        seed: random seed (scene, rig and point subsampling derive their seeds from it).
        num_views: ``V`` (reference + ``V - 1`` sources).
        height: ``H``, a multiple of 32.
        width: ``W``, a multiple of 32.
        num_depth: ``D`` (192 on DTU).
        difficulty: :class:`Difficulty` knobs of :func:`random_scene`.
        depth_interval: hypothesis spacing; chosen to cover the reference depth if ``None``
            (DTU uses 2.5 × 1.06 mm from 425 mm), see :func:`covering_depth_values`.
        depth_margin: relative margin of ``depth_values`` around the reference depth range.
        depth_min: fixed first hypothesis, e.g. 425 mm (with ``depth_interval=2.65``: DTU's planes).
        distance: camera-to-target distance (mm).
        min_angle: smallest source-view angle (degrees).
        max_angle: largest source-view angle (degrees).
        shading: ``"lambertian"`` or ``"none"``.
        wavelength_px: shortest texture wavelength, in pixel footprints at the backdrop's depth.
        with_points: compute ``points``; if False it is an empty ``(0, 3)`` tensor.
        max_points: randomly keep at most this many ``points``.

    Returns:
        :class:`SyntheticSample`.

    Convention:
        See the module docstring.

    Example:
        >>> sample = make_sample(0, num_views=2, height=64, width=96, num_depth=32)
        >>> sample.images.shape, sample.depth_ms["stage1"].shape, sample.depth_values.shape
        (torch.Size([2, 3, 64, 96]), torch.Size([16, 24]), torch.Size([32]))
    """
    check_image_size(height, width)
    check_positive_int(num_views, "num_views")
    check_positive_int(num_depth, "num_depth", minimum=2)
    gen = torch.Generator().manual_seed(int(seed))
    scene_seed, rig_seed = (int(s) for s in torch.randint(0, 2**31 - 1, (2,), generator=gen))
    focal = DTU_FOCAL_PER_WIDTH * width
    K, E = dtu_like_rig(
        num_views, height, width, distance, focal, min_angle=min_angle, max_angle=max_angle, seed=rig_seed
    )
    texture_scale = wavelength_px * (distance + _BACKDROP_DISTANCE) / focal
    scene = random_scene(scene_seed, difficulty, texture_scale=texture_scale, backdrop_distance=_BACKDROP_DISTANCE)
    rendered = render_scene(scene, K, E, height, width, shading=shading)
    depth_ms, mask_ms = {}, {}
    for stage, scale in STAGE_SCALES.items():
        if scale == 1.0:
            depth_ms[stage], mask_ms[stage] = rendered.depth[0], rendered.mask[0]
            continue
        K_stage = scale_intrinsics(K[:1], scale, mode="stride")
        depth, mask = render_depth(scene, K_stage, E[:1], int(height * scale), int(width * scale))
        depth_ms[stage], mask_ms[stage] = depth[0], mask[0]
    if bool(mask_ms["stage3"].any()):
        depth_values = covering_depth_values(
            depth_ms["stage3"], mask_ms["stage3"], num_depth, depth_interval, depth_margin, depth_min
        )
    else:
        logger.warning("the reference view sees nothing; depth_values span distance ± 200 mm")
        fallback = torch.tensor([[distance - 200.0, distance + 200.0]])
        depth_values = covering_depth_values(fallback, torch.ones_like(fallback, dtype=torch.bool), num_depth)
    K32, E32 = K.to(torch.float32), E.to(torch.float32)
    if with_points:
        points = _surface_points(rendered.depth, rendered.mask, K32, E32, max_points, gen)
    else:
        points = torch.zeros(0, 3)
    return SyntheticSample(rendered.images, K32, E32, depth_ms, mask_ms, depth_values, points, scene)
