"""Pinhole cameras: a small typed structure, intrinsics scaling and the CasMVSNet adapter.

Convention:
    - ``intrinsics`` ``K`` is ``(B, V, 3, 3)``, valid at the resolution of the tensor it is applied to.
    - ``extrinsics`` is world→camera ``(B, V, 4, 4)`` with OpenCV axes (+x right, +y down, +z forward).
    - View index 0 is the reference view.
    - Pixel centres sit at integer coordinates: pixel ``(u, v)`` covers ``[u - 0.5, u + 0.5]``.
    - A projection matrix is ``K`` padded to 4×4 times the extrinsic: ``P = [[K, 0], [0, 1]] @ E``, so
      ``P @ [X, Y, Z, 1] = [u z, v z, z, 1]``.
    - CasMVSNet layout: ``proj_matrices (B, V, 2, 4, 4)``; ``[..., 0, :, :]`` is the extrinsic and
      ``[..., 1, :3, :3]`` is ``K`` at that stage's resolution.
    - Valid cameras (checked by every public function here, see :mod:`mvsblocks.geometry.validation`):
      finite, ``fx, fy > 0``, ``K``'s last row ``[0, 0, 1]``, ``E``'s last row ``[0, 0, 0, 1]``, invertible.
    - ``K`` and ``E`` are combined, so they must share one floating dtype and one device (checked where they
      are passed in, naming both; cast with ``.to()``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Union

import torch

from mvsblocks._checks import check_choice, check_floating, check_like, check_nonempty, check_rules, check_shape
from mvsblocks.geometry.validation import check_layout_shape, extrinsics_rules, intrinsics_rules

__all__ = [
    "Cameras",
    "cameras_from_casmvsnet",
    "cameras_to_casmvsnet",
    "casmvsnet_projection_matrices",
    "check_casmvsnet_layout",
    "pad_intrinsics",
    "projection_matrices",
    "relative_pose",
    "scale_intrinsics",
    "stage_cameras_from_casmvsnet",
]

Scale = Union[float, Sequence[float]]


def pad_intrinsics(intrinsics: torch.Tensor) -> torch.Tensor:
    """Pad ``K (..., 3, 3)`` to ``(..., 4, 4)`` with a unit bottom-right entry."""
    check_shape(intrinsics, "intrinsics", ["*", "3", "3"])
    padded = torch.zeros(*intrinsics.shape[:-2], 4, 4, dtype=intrinsics.dtype, device=intrinsics.device)
    padded[..., :3, :3] = intrinsics
    padded[..., 3, 3] = 1.0
    return padded


def _check_cameras(intrinsics: torch.Tensor, extrinsics: torch.Tensor, names: tuple[str, str]) -> None:
    check_rules(intrinsics_rules(intrinsics, names[0]) + extrinsics_rules(extrinsics, names[1]))


def projection_matrices(
    intrinsics: torch.Tensor, extrinsics: torch.Tensor, *, check_values: bool = True
) -> torch.Tensor:
    """4×4 projection matrices ``P = pad(K) @ E`` for ``K (..., 3, 3)`` and world→camera ``E (..., 4, 4)``.

    Only the top three rows of ``E`` are used, exactly like CasMVSNet's ``K @ E[:3, :4]``; the bottom
    row of the result is copied from ``E``. ``check_values`` validates both (one device sync; callers
    that validated them once may skip it).

    Example:
        >>> K = torch.tensor([[100.0, 0, 32], [0, 100, 24], [0, 0, 1]])
        >>> P = projection_matrices(K, torch.eye(4))
        >>> P[:3, :3].equal(K)
        True
    """
    check_layout_shape(intrinsics, "intrinsics", ["*", "3", "3"])
    check_layout_shape(extrinsics, "extrinsics", ["*", "4", "4"])
    check_like(extrinsics, "extrinsics", intrinsics, "intrinsics")
    if check_values:
        _check_cameras(intrinsics, extrinsics, ("intrinsics", "extrinsics"))
    proj = extrinsics.clone()
    proj[..., :3, :4] = intrinsics @ extrinsics[..., :3, :4]
    return proj


def scale_intrinsics(intrinsics: torch.Tensor, scale: Scale, mode: str = "stride") -> torch.Tensor:
    """Intrinsics for an image resampled by ``scale`` (``(sx, sy)`` or one factor for both).

    Args:
        intrinsics: ``K (..., 3, 3)``.
        scale: new size / old size, e.g. ``0.25`` for the 1/4 pyramid level.
        mode: ``"stride"`` multiplies the first two rows by the scale (``c' = s c``). That is exact for
            features made by strided convolutions, whose pixel ``i`` sits on input pixel ``i / s``, and it
            is the DTU/CasMVSNet convention. ``"resize"`` is exact for an image resized with
            half-pixel-centred interpolation (``align_corners=False``): ``c' = s (c + 0.5) - 0.5``.

    Returns:
        The scaled ``K (..., 3, 3)``.
    """
    check_shape(intrinsics, "intrinsics", ["*", "3", "3"])
    check_choice(mode, "mode", ("stride", "resize"))
    sx, sy = (float(scale), float(scale)) if isinstance(scale, (int, float)) else map(float, scale)
    if not (0 < sx < float("inf") and 0 < sy < float("inf")):
        raise ValueError(f"`scale` must be positive, got {scale!r}")
    scaled = intrinsics.clone()
    scaled[..., 0, :] = intrinsics[..., 0, :] * sx
    scaled[..., 1, :] = intrinsics[..., 1, :] * sy
    if mode == "resize":
        scaled[..., 0, 2] += 0.5 * (sx - 1.0)
        scaled[..., 1, 2] += 0.5 * (sy - 1.0)
    return scaled


def relative_pose(
    ref_extrinsics: torch.Tensor, src_extrinsics: torch.Tensor, *, check_values: bool = True
) -> torch.Tensor:
    """The rigid transform ``src_T_ref = E_src @ inv(E_ref)`` that maps reference-camera points to the source.

    Args:
        ref_extrinsics: world→reference ``(..., 4, 4)``, rigid (``inv(R) = Rᵀ``).
        src_extrinsics: world→source ``(..., 4, 4)``.
        check_values: check both extrinsics (finite, invertible, last row ``[0, 0, 0, 1]``).

    Returns:
        ``src_T_ref (..., 4, 4)``.
    """
    check_layout_shape(ref_extrinsics, "ref_extrinsics", ["*", "4", "4"])
    check_layout_shape(src_extrinsics, "src_extrinsics", ["*", "4", "4"])
    check_like(src_extrinsics, "src_extrinsics", ref_extrinsics, "ref_extrinsics")
    if check_values:
        check_rules(
            extrinsics_rules(ref_extrinsics, "ref_extrinsics") + extrinsics_rules(src_extrinsics, "src_extrinsics")
        )
    rot = ref_extrinsics[..., :3, :3]
    trans = ref_extrinsics[..., :3, 3:]
    ref_inv = torch.zeros_like(ref_extrinsics)
    ref_inv[..., :3, :3] = rot.transpose(-1, -2)
    ref_inv[..., :3, 3:] = -rot.transpose(-1, -2) @ trans
    ref_inv[..., 3, 3] = 1.0
    return src_extrinsics @ ref_inv


def check_casmvsnet_layout(proj_matrices: torch.Tensor, name: str = "proj_matrices", check_values: bool = True) -> None:
    """Raise unless ``proj_matrices`` is a valid CasMVSNet stage ``(B, V, 2, 4, 4)`` (shape, dtype, cameras)."""
    check_layout_shape(proj_matrices, name, ["B", "V", "2", "4", "4"])
    check_floating(proj_matrices, name)
    check_nonempty(proj_matrices, name, ["B", "V"])
    if check_values:
        names = (f"{name}[..., 1, :3, :3] (intrinsics)", f"{name}[..., 0, :, :] (extrinsics)")
        _check_cameras(proj_matrices[:, :, 1, :3, :3], proj_matrices[:, :, 0], names)


def casmvsnet_projection_matrices(proj_matrices: torch.Tensor, *, check_values: bool = True) -> torch.Tensor:
    """Combine the CasMVSNet layout ``(B, V, 2, 4, 4)`` into 4×4 projection matrices ``(B, V, 4, 4)``.

    ``check_values`` validates the cameras in the layout (see :func:`check_casmvsnet_layout`).

    Example:
        >>> layout = torch.eye(4).repeat(1, 2, 2, 1, 1)
        >>> casmvsnet_projection_matrices(layout).shape
        torch.Size([1, 2, 4, 4])
    """
    check_casmvsnet_layout(proj_matrices, check_values=check_values)
    return projection_matrices(proj_matrices[:, :, 1, :3, :3], proj_matrices[:, :, 0], check_values=False)


@dataclass(frozen=True)
class Cameras:
    """Pinhole cameras of ``V`` views for ``B`` batch items (view 0 is the reference).

    Args:
        intrinsics: ``K (B, V, 3, 3)`` at the resolution the cameras describe.
        extrinsics: world→camera ``(B, V, 4, 4)``, OpenCV axes.

    Raises:
        ValueError: wrong shapes, ``B`` or ``V`` of 0, tensors on two devices, or invalid values
            (non-finite, ``fx`` or ``fy`` not positive, a wrong last row, a singular matrix; one device sync
            per construction).
        TypeError: non-floating tensors, or two dtypes (``Cameras(K.double(), E.float())``).

    Convention:
        See :mod:`mvsblocks.geometry.cameras`: pixel centres at integer coordinates, depth is camera z.

    Example:
        >>> K = torch.tensor([[100.0, 0, 32], [0, 100, 24], [0, 0, 1]]).expand(1, 2, 3, 3)
        >>> E = torch.eye(4).repeat(1, 2, 1, 1)
        >>> cams = Cameras(K, E)
        >>> cams.scaled(0.5).intrinsics[0, 0, 0, 0].item()
        50.0
        >>> cams.projection_matrices().shape
        torch.Size([1, 2, 4, 4])
    """

    intrinsics: torch.Tensor
    extrinsics: torch.Tensor

    def __post_init__(self) -> None:
        self._check_shapes()
        _check_cameras(self.intrinsics, self.extrinsics, ("intrinsics", "extrinsics"))

    def _check_shapes(self) -> None:
        check_layout_shape(self.intrinsics, "intrinsics", ["B", "V", "3", "3"])
        check_layout_shape(self.extrinsics, "extrinsics", ["B", "V", "4", "4"])
        check_floating(self.intrinsics, "intrinsics")
        check_floating(self.extrinsics, "extrinsics")
        check_like(self.extrinsics, "extrinsics", self.intrinsics, "intrinsics")
        if self.intrinsics.shape[:2] != self.extrinsics.shape[:2]:
            raise ValueError(
                f"`intrinsics` (B, V)={tuple(self.intrinsics.shape[:2])} and `extrinsics` "
                f"(B, V)={tuple(self.extrinsics.shape[:2])} must agree"
            )
        check_nonempty(self.intrinsics, "intrinsics", ["B", "V"])

    @classmethod
    def unchecked(cls, intrinsics: torch.Tensor, extrinsics: torch.Tensor) -> Cameras:
        """Cameras whose values the caller has validated (shapes and dtypes are still checked).

        For hot paths that validated the tensors once, e.g. with :func:`check_casmvsnet_layout`.
        """
        cameras = object.__new__(cls)
        object.__setattr__(cameras, "intrinsics", intrinsics)
        object.__setattr__(cameras, "extrinsics", extrinsics)
        cameras._check_shapes()
        return cameras

    @property
    def batch_size(self) -> int:
        """``B``."""
        return self.intrinsics.shape[0]

    @property
    def num_views(self) -> int:
        """``V`` (reference included)."""
        return self.intrinsics.shape[1]

    def to(self, *args, **kwargs) -> Cameras:
        """Move or cast both tensors, like :meth:`torch.Tensor.to`.

        A move that keeps the dtypes keeps the values, so it is not validated again; a cast is (it may
        overflow, e.g. to float16).
        """
        K, E = self.intrinsics.to(*args, **kwargs), self.extrinsics.to(*args, **kwargs)
        if K.dtype == self.intrinsics.dtype and E.dtype == self.extrinsics.dtype:
            return Cameras.unchecked(K, E)
        return Cameras(K, E)

    def scaled(self, scale: Scale, mode: str = "stride") -> Cameras:
        """Cameras for a pyramid level; see :func:`scale_intrinsics`."""
        return Cameras.unchecked(scale_intrinsics(self.intrinsics, scale, mode), self.extrinsics)

    def projection_matrices(self) -> torch.Tensor:
        """``(B, V, 4, 4)`` projection matrices; see :func:`projection_matrices`."""
        return projection_matrices(self.intrinsics, self.extrinsics, check_values=False)

    def relative_poses(self) -> torch.Tensor:
        """``src_T_ref (B, V, 4, 4)`` for every view (identity at view 0)."""
        return relative_pose(self.extrinsics[:, :1], self.extrinsics, check_values=False)

    def centers(self) -> torch.Tensor:
        """Camera centres in world coordinates, ``(B, V, 3)``."""
        rot = self.extrinsics[..., :3, :3]
        trans = self.extrinsics[..., :3, 3:]
        return (-rot.transpose(-1, -2) @ trans).squeeze(-1)

    def select_views(self, index: Sequence[int]) -> Cameras:
        """Cameras for a subset/reordering of views (the first index becomes the reference)."""
        idx = torch.as_tensor(list(index), device=self.intrinsics.device, dtype=torch.long)
        return Cameras.unchecked(self.intrinsics[:, idx], self.extrinsics[:, idx])


def cameras_from_casmvsnet(proj_matrices: torch.Tensor) -> Cameras:
    """Build :class:`Cameras` from one stage of the CasMVSNet layout ``(B, V, 2, 4, 4)`` (validated)."""
    check_casmvsnet_layout(proj_matrices)
    return Cameras.unchecked(proj_matrices[:, :, 1, :3, :3].contiguous(), proj_matrices[:, :, 0].contiguous())


def cameras_to_casmvsnet(
    cameras: Cameras, stage_scales: Sequence[float] = (0.25, 0.5, 1.0), mode: str = "stride"
) -> dict[str, torch.Tensor]:
    """The CasMVSNet ``proj_matrices`` dict ``{"stage1": (B, V, 2, 4, 4), ...}`` from full-resolution cameras.

    Args:
        cameras: cameras at the image resolution.
        stage_scales: the resolution of each stage relative to the image (stage1 first).
        mode: intrinsics scaling mode, see :func:`scale_intrinsics`.
    """
    out = {}
    for index, scale in enumerate(stage_scales):
        K = scale_intrinsics(cameras.intrinsics, scale, mode)
        layout = torch.zeros(cameras.batch_size, cameras.num_views, 2, 4, 4, dtype=K.dtype, device=K.device)
        layout[:, :, 0] = cameras.extrinsics
        layout[:, :, 1, :3, :3] = K
        layout[:, :, 1, 3, 3] = 1.0
        out[f"stage{index + 1}"] = layout
    return out


def stage_cameras_from_casmvsnet(proj_matrices: Mapping[str, torch.Tensor]) -> list[Cameras]:
    """:class:`Cameras` per stage from a CasMVSNet ``proj_matrices`` dict, ordered stage1, stage2, ..."""
    if not isinstance(proj_matrices, Mapping):
        raise TypeError(
            f"`proj_matrices` must be a dict {{'stage1': (B, V, 2, 4, 4), ...}}, got {type(proj_matrices).__name__}"
        )
    keys = sorted((k for k in proj_matrices if k.startswith("stage") and k[5:].isdigit()), key=lambda k: int(k[5:]))
    if not keys:
        raise ValueError("`proj_matrices` must have keys 'stage1', 'stage2', ...; got " + repr(list(proj_matrices)))
    return [cameras_from_casmvsnet(proj_matrices[k]) for k in keys]
