"""Realistic synthetic MVS samples: photo-like cluttered scenes, varied rigs and per-view camera effects.

:func:`make_realistic_sample` draws, from one seed, a rig (:mod:`~.capture_rigs`), a field of view, a
target distance and a depth range, a cluttered scene (:mod:`~.cluttered`) with Blinn–Phong highlights and
shadow bands (:mod:`~.shading`), then per-view camera effects (:mod:`~.photometric`). The depth stays
the exact ray-cast camera z at every stage; only colours carry the effects.
:class:`RealisticMVSDataset` serves such samples as CasMVSNet batch dicts.

Convention:
    As :mod:`~.sample`: ``stage1`` = image/4 ... ``stage3`` = full resolution, stage depth ray cast
    exactly with stride-scaled intrinsics, view 0 the reference (``E[0] = I``), scene units mm.
    ``depth_values = lo + arange(D) * (hi - lo) / (D - 1)`` with ``lo`` 3-20 % below the nearest visible
    depth and ``hi`` 3-25 % beyond the farthest (the loose range a user would give).
"""

from __future__ import annotations

import math
import operator
from typing import Optional, Union

import torch
from torch.utils.data import Dataset

from mvsblocks.geometry import depth_to_points, scale_intrinsics
from mvsblocks.synthetic.capture_rigs import capture_rig
from mvsblocks.synthetic.cluttered import cluttered_scene
from mvsblocks.synthetic.dataset import item_seed, sample_to_casmvsnet
from mvsblocks.synthetic.draws import choice, uniform
from mvsblocks.synthetic.patterns import TEXTURE_SOURCES
from mvsblocks.synthetic.photometric import CameraEffects, apply_camera_effects, random_camera_effects
from mvsblocks.synthetic.realism import Realism, RealismMix
from mvsblocks.synthetic.render import cast_views, render_depth
from mvsblocks.synthetic.sample import STAGE_SCALES, SyntheticSample, check_image_size
from mvsblocks.synthetic.shading import shade_view
from mvsblocks.validation import check_choice, check_positive_int

__all__ = ["PLANE_COUNTS", "RealisticMVSDataset", "make_realistic_sample", "realistic_shape"]

PLANE_COUNTS = (128, 192, 256)  # initial plane counts drawn when none is given


def realistic_shape(seed: int, num_views: int, height: int, width: int) -> tuple[int, int, int]:
    """``(V, H, W)`` drawn from ``seed``: ``V`` in ``[2, num_views]``, sizes multiples of 32 up to the caps.

    ``H`` is one of the multiples of 32 in ``[height - 64, height]`` (at least 64, or ``height`` if smaller) and
    ``W`` one in ``[max(H, width - 96), width]`` (landscape), so a run sees a dozen shapes (each new shape
    costs the convolution kernels a set-up).

    Example:
        >>> v, h, w = realistic_shape(0, 5, 160, 224)
        >>> 2 <= v <= 5 and h % 32 == 0 and w % 32 == 0 and h <= 160 and w <= 224
        True
    """
    check_positive_int(num_views, "num_views", 2)
    check_image_size(height, width)
    gen = torch.Generator().manual_seed(int(seed) ^ 0x5EED)
    views = int(torch.randint(2, num_views + 1, (), generator=gen))
    h = choice(gen, list(range(max(min(64, height), height - 64), height + 1, 32)))
    w = choice(gen, list(range(min(max(h, width - 96), width), width + 1, 32)))
    return views, h, w


def _depth_values(depth: torch.Tensor, mask: torch.Tensor, num_depth: int, gen: torch.Generator) -> torch.Tensor:
    valid = depth[mask].double()
    low = float(valid.min()) * uniform(gen, 0.8, 0.97)
    high = float(valid.max()) * uniform(gen, 1.03, 1.25)
    return (low + torch.arange(num_depth, dtype=torch.float64) * (high - low) / (num_depth - 1)).to(torch.float32)


def _rig_spread(kind: str, realism: Realism, gen: torch.Generator) -> float:
    if kind in ("arc", "orbit"):
        return uniform(gen, *realism.angle)
    return uniform(gen, *realism.baseline)


def make_realistic_sample(
    seed: int,
    num_views: int = 3,
    height: int = 128,
    width: int = 160,
    num_depth: Optional[int] = 192,
    *,
    split: str = "train",
    realism: Union[Realism, RealismMix, None] = None,
    with_points: bool = False,
) -> SyntheticSample:
    """A realistic scene seen by a random rig, with exact multi-stage ground truth; deterministic in ``seed``.

    Args:
        seed: random seed.
        num_views: ``V >= 2``.
        height: ``H``, a multiple of 32.
        width: ``W``, a multiple of 32.
        num_depth: ``D``, the initial planes; ``None`` draws one of :data:`PLANE_COUNTS`.
        split: texture sources, ``"train"`` or ``"heldout"`` (see :data:`~.patterns.TEXTURE_SOURCES`).
        realism: the :class:`~.realism.Realism` knobs (rigs, difficulties); ``Realism()`` if ``None``; a
            :class:`~.realism.RealismMix` draws its part from ``seed`` (:meth:`~.realism.RealismMix.pick`).
        with_points: also compute ``points`` (all views' exact surface points); else ``(0, 3)``.

    Returns:
        :class:`~.sample.SyntheticSample` (``scene`` is the geometry; colours include every effect).

    Example:
        >>> s = make_realistic_sample(0, num_views=2, height=64, width=96, num_depth=64)
        >>> s.images.shape, s.depth_ms["stage1"].shape, bool(s.mask_ms["stage3"].any())
        (torch.Size([2, 3, 64, 96]), torch.Size([16, 24]), True)
    """
    check_image_size(height, width)
    check_positive_int(num_views, "num_views", 2)
    if num_depth is not None:
        check_positive_int(num_depth, "num_depth", 2)
    check_choice(split, "split", tuple(TEXTURE_SOURCES))
    realism = Realism() if realism is None else realism.pick(seed)
    gen = torch.Generator().manual_seed(int(seed))
    kind = choice(gen, realism.rigs)
    focal = (width / 2) / math.tan(math.radians(uniform(gen, *realism.fov)) / 2)
    distance = math.exp(uniform(gen, math.log(realism.distance[0]), math.log(realism.distance[1])))
    far = distance * uniform(gen, *realism.far_background)
    near = distance * uniform(gen, 0.35, 0.8)
    K, E = capture_rig(kind, num_views, height, width, focal, distance, _rig_spread(kind, realism, gen), gen)
    built = cluttered_scene(
        gen, K[0], height, width, distance=distance, near=near, far=far, realism=realism, split=split
    )
    low_light, noisy = uniform(gen, 0, 1) < realism.low_light, uniform(gen, 0, 1) < realism.noisy
    views = cast_views(built.scene.primitives, K, E, height, width)
    radiances = [shade_view(built.scene.primitives, built.materials, view, built.lighting) for view in views]
    # auto exposure: the reference's mean brightness lands in [0.3, 0.55] before per-view effects
    brightness = uniform(gen, 0.3, 0.55) / float(radiances[0].mean().clamp_min(1e-3))
    images, depths = [], []
    for view, radiance in zip(views, radiances):
        effects = random_camera_effects(gen, low_light=low_light, noisy=noisy)
        effects = effects if realism.camera_effects else CameraEffects()
        images.append(apply_camera_effects(radiance * brightness, effects, gen))
        depths.append(view.hits.depth.reshape(height, width))
    depth = torch.stack(depths)
    mask = torch.isfinite(depth)
    depth = torch.where(mask, depth, torch.zeros_like(depth)).to(torch.float32)
    depth_ms, mask_ms = {"stage3": depth[0]}, {"stage3": mask[0]}
    for stage, scale in STAGE_SCALES.items():
        if scale != 1.0:
            K_stage = scale_intrinsics(K[:1], scale, mode="stride")
            d, m = render_depth(built.scene, K_stage, E[:1], int(height * scale), int(width * scale))
            depth_ms[stage], mask_ms[stage] = d[0], m[0]
    planes = choice(gen, PLANE_COUNTS) if num_depth is None else num_depth
    depth_values = _depth_values(depth[0], mask[0], planes, gen)
    K32, E32 = K.to(torch.float32), E.to(torch.float32)
    points = depth_to_points(depth, K32, E32)[mask].contiguous() if with_points else torch.zeros(0, 3)
    depth_ms = {stage: depth_ms[stage] for stage in STAGE_SCALES}
    mask_ms = {stage: mask_ms[stage] for stage in STAGE_SCALES}
    return SyntheticSample(torch.stack(images), K32, E32, depth_ms, mask_ms, depth_values, points, built.scene)


class RealisticMVSDataset(Dataset):
    """Realistic synthetic scenes (:func:`make_realistic_sample`) as CasMVSNet batch dicts.

    Args:
        length: number of items.
        seed: dataset seed; item ``i`` depends only on ``(seed, i)``.
        split: texture sources, ``"train"`` or ``"heldout"``.
        num_views: ``V`` (with ``mixed_shapes``: the most views).
        height: ``H``, a multiple of 32 (with ``mixed_shapes``: the largest).
        width: ``W``, a multiple of 32 (with ``mixed_shapes``: the largest).
        num_depth: initial planes, or ``None`` to draw them per item from :data:`PLANE_COUNTS`.
        mixed_shapes: each item draws ``(V, H, W)`` with :func:`realistic_shape`; such items batch only
            with batch size 1.
        realism: the :class:`~.realism.Realism` knobs, or a :class:`~.realism.RealismMix` (each item draws its part).

    Example:
        >>> ds = RealisticMVSDataset(2, seed=0, num_views=2, height=64, width=64, num_depth=32)
        >>> ds[0]["imgs"].shape, ds[0]["depth"]["stage1"].shape
        (torch.Size([2, 3, 64, 64]), torch.Size([16, 16]))
    """

    def __init__(
        self,
        length: int,
        seed: int = 0,
        *,
        split: str = "train",
        num_views: int = 3,
        height: int = 128,
        width: int = 160,
        num_depth: Optional[int] = None,
        mixed_shapes: bool = False,
        realism: Union[Realism, RealismMix, None] = None,
    ) -> None:
        check_positive_int(length, "length", minimum=0)
        check_positive_int(num_views, "num_views", 2)
        check_image_size(height, width)
        check_choice(split, "split", tuple(TEXTURE_SOURCES))
        if num_depth is not None:
            check_positive_int(num_depth, "num_depth", 2)
        self.length, self.seed, self.split = length, int(seed), split
        self.num_views, self.height, self.width, self.num_depth = num_views, height, width, num_depth
        self.mixed_shapes = bool(mixed_shapes)
        self.realism = Realism() if realism is None else realism

    def __len__(self) -> int:
        return self.length

    def _index(self, index: int) -> int:
        if isinstance(index, bool):
            raise TypeError("`index` must be an integer, got bool")
        index = operator.index(index)
        if index < 0:
            index += self.length
        if not 0 <= index < self.length:
            raise IndexError(f"`index` {index} out of range for a dataset of length {self.length}")
        return index

    def sample(self, index: int, with_points: bool = True) -> SyntheticSample:
        """The full :class:`~.sample.SyntheticSample` of item ``index``."""
        seed = item_seed(self.seed, self._index(index))
        shape = (self.num_views, self.height, self.width)
        if self.mixed_shapes:
            shape = realistic_shape(seed, self.num_views, self.height, self.width)
        views, height, width = shape
        return make_realistic_sample(
            seed,
            views,
            height,
            width,
            self.num_depth,
            split=self.split,
            realism=self.realism,
            with_points=with_points,
        )

    def __getitem__(self, index: int) -> dict[str, object]:
        """The CasMVSNet batch dict of item ``index``."""
        return sample_to_casmvsnet(self.sample(index, with_points=False))
