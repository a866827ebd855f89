"""A procedurally generated MVS dataset that yields CasMVSNet-style batch dicts.

Convention:
    Item ``i`` is :func:`~mvsblocks.synthetic.sample.make_sample` with a seed mixed from
    ``(seed, i)``, so it is deterministic and independent of worker order. Its dict holds

    - ``imgs`` ``(V, 3, H, W)`` float32 in ``[0, 1]``;
    - ``proj_matrices`` ``{"stage1": (V, 2, 4, 4), "stage2": ..., "stage3": ...}`` float32, where
      ``[..., 0, :, :]`` is the world→camera extrinsic and ``[..., 1, :3, :3]`` is ``K`` at that stage's
      resolution (stride scaling: stage1 = image/4), ``[..., 1, 3, 3] = 1``;
    - ``depth`` ``{"stage1": (H/4, W/4), "stage2": (H/2, W/2), "stage3": (H, W)}`` float32 (reference view);
    - ``mask`` the same keys, float32 in ``{0, 1}``;
    - ``depth_values`` ``(D,)`` float32.

    With ``camera_form="cameras"`` the item holds ``cameras``, float32 :class:`~mvsblocks.geometry.Cameras`
    ``(1, V)`` at the image resolution, instead of ``proj_matrices``; batch such items with
    :func:`mvsblocks.data.collate_mvs`. After the collate every tensor gains a leading ``B``.
"""

from __future__ import annotations

import operator
from typing import Optional

import torch
from torch.utils.data import Dataset

from mvsblocks.data.batches import CAMERA_FORMS
from mvsblocks.geometry import Cameras, cameras_to_casmvsnet
from mvsblocks.synthetic.render import DEFAULT_WAVELENGTH_PX
from mvsblocks.synthetic.sample import STAGE_SCALES, SyntheticSample, check_image_size, make_sample
from mvsblocks.synthetic.scene import Difficulty
from mvsblocks.validation import check_choice, check_positive_int

__all__ = ["SyntheticMVSDataset", "item_seed", "sample_to_casmvsnet"]

_MASK64 = (1 << 64) - 1


def item_seed(seed: int, index: int) -> int:
    """A 63-bit seed mixed from ``(seed, index)`` (SplitMix64 finaliser), so nearby pairs don't collide.

    Example:
        >>> item_seed(0, 1) != item_seed(1, 0)
        True
    """
    z = (int(seed) * 0x9E3779B97F4A7C15 + int(index) + 0x632BE59BD9B4E019) & _MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
    return (z ^ (z >> 31)) >> 1


def sample_to_casmvsnet(sample: SyntheticSample, camera_form: str = "casmvsnet") -> dict[str, object]:
    """The batch dict (see the module docstring) of one :class:`SyntheticSample`, cameras in ``camera_form``."""
    check_choice(camera_form, "camera_form", CAMERA_FORMS)
    cameras = Cameras(sample.intrinsics[None], sample.extrinsics[None])
    if camera_form == "cameras":
        views: dict[str, object] = {"cameras": cameras.to(torch.float32)}
    else:
        proj = cameras_to_casmvsnet(cameras, stage_scales=tuple(STAGE_SCALES.values()), mode="stride")
        views = {"proj_matrices": {stage: proj[stage][0].to(torch.float32) for stage in STAGE_SCALES}}
    return {
        "imgs": sample.images.to(torch.float32),
        **views,
        "depth": {stage: sample.depth_ms[stage].to(torch.float32) for stage in STAGE_SCALES},
        "mask": {stage: sample.mask_ms[stage].to(torch.float32) for stage in STAGE_SCALES},
        "depth_values": sample.depth_values.to(torch.float32),
    }


class SyntheticMVSDataset(Dataset):
    """Random DTU-like scenes with exact ground truth, as CasMVSNet batch dicts.

    Args:
        length: number of items.
        seed: dataset seed; item ``i`` depends only on ``(seed, i)``.
        num_views: ``V``.
        height: ``H``, a multiple of 32.
        width: ``W``, a multiple of 32.
        num_depth: ``D``.
        difficulty: :class:`Difficulty` knobs of the scenes.
        depth_interval: fixed hypothesis spacing, or ``None`` to cover each reference depth range.
        depth_margin: relative margin of ``depth_values``.
        depth_min: fixed first hypothesis (e.g. DTU's 425 mm), or ``None`` to follow each scene.
        distance: camera-to-target distance (mm).
        min_angle: smallest source-view angle (degrees).
        max_angle: largest source-view angle (degrees).
        shading: ``"lambertian"`` or ``"none"``.
        wavelength_px: shortest texture wavelength in pixel footprints.
        camera_form: ``"casmvsnet"`` (the ``proj_matrices`` dict) or ``"cameras"`` (:class:`Cameras`).

    Convention:
        See the module docstring for the item layout.

    Example:
        >>> ds = SyntheticMVSDataset(length=2, seed=0, num_views=2, height=32, width=64, num_depth=16)
        >>> item = ds[0]
        >>> item["imgs"].shape, item["proj_matrices"]["stage1"].shape, item["depth"]["stage1"].shape
        (torch.Size([2, 3, 32, 64]), torch.Size([2, 2, 4, 4]), torch.Size([8, 16]))
    """

    def __init__(
        self,
        length: int,
        seed: int = 0,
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
        camera_form: str = "casmvsnet",
    ) -> None:
        check_positive_int(length, "length", minimum=0)
        check_choice(camera_form, "camera_form", CAMERA_FORMS)
        self.camera_form = camera_form
        check_positive_int(num_views, "num_views")
        check_positive_int(num_depth, "num_depth", minimum=2)
        check_image_size(height, width)
        self.length = length
        self.seed = int(seed)
        self.num_views, self.height, self.width, self.num_depth = num_views, height, width, num_depth
        self.options = {
            "difficulty": difficulty,
            "depth_interval": depth_interval,
            "depth_margin": depth_margin,
            "depth_min": depth_min,
            "distance": distance,
            "min_angle": min_angle,
            "max_angle": max_angle,
            "shading": shading,
            "wavelength_px": wavelength_px,
        }

    def __len__(self) -> int:
        return self.length

    def sample(self, index: int) -> SyntheticSample:
        """The full :class:`SyntheticSample` of item ``index`` (with ground-truth points)."""
        return self._make(index, with_points=True)

    def _make(self, index: int, with_points: bool) -> SyntheticSample:
        if isinstance(index, bool):
            raise TypeError("`index` must be an integer, got bool")
        try:
            index = operator.index(index)
        except TypeError:
            raise TypeError(f"`index` must be an integer, got {type(index).__name__}") from None
        if index < 0:
            index += self.length
        if not 0 <= index < self.length:
            raise IndexError(f"`index` {index} out of range for a dataset of length {self.length}")
        return make_sample(
            item_seed(self.seed, index),
            self.num_views,
            self.height,
            self.width,
            self.num_depth,
            with_points=with_points,
            **self.options,
        )

    def __getitem__(self, index: int) -> dict[str, object]:
        """The batch dict of item ``index`` (see the module docstring)."""
        return sample_to_casmvsnet(self._make(index, with_points=False), self.camera_form)
