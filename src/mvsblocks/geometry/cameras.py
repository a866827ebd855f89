"""Pinhole cameras: the one camera type, and the adapters from and to the other camera forms.

:class:`Cameras` (``K`` and world→camera ``E``) is what every block takes. The other forms in
circulation are converted here, at the edges, and back:

- the CasMVSNet ``proj_matrices`` dict ``{"stage1": (B, V, 2, 4, 4), ...}``: :func:`cameras_to_casmvsnet`,
  :func:`stage_cameras_from_casmvsnet`; one stage: :func:`cameras_from_casmvsnet`,
  :func:`casmvsnet_projection_matrices`, :func:`check_casmvsnet_layout`;
- raw projection matrices ``pad(K) @ E (B, V, 4, 4)``: :func:`projection_matrices` and back
  :func:`cameras_from_projection_matrices`; ``(K, E)`` pairs: ``Cameras(K, E)`` and its fields.

Convention:
    - ``intrinsics`` ``K`` is ``(B, V, 3, 3)``, valid at the resolution of the tensor it is applied to.
    - ``extrinsics`` is world→camera ``(B, V, 4, 4)`` with OpenCV axes (+x right, +y down, +z forward).
    - View index 0 is the reference view.
    - Pixel centres sit at integer coordinates: pixel ``(u, v)`` covers ``[u - 0.5, u + 0.5]``.
    - A projection matrix is ``K`` padded to 4×4 times the extrinsic: ``P = [[K, 0], [0, 1]] @ E``, so
      ``P @ [X, Y, Z, 1] = [u z, v z, z, 1]``.
    - CasMVSNet layout: ``proj_matrices (B, V, 2, 4, 4)``; ``[..., 0, :, :]`` is the extrinsic and
      ``[..., 1, :3, :3]`` is ``K`` at that stage's resolution.
    - Valid cameras (checked by every public function here, see :mod:`mvsblocks.validation.cameras`):
      finite, ``fx, fy > 0``, ``K``'s last row ``[0, 0, 1]``, ``E``'s last row ``[0, 0, 0, 1]``, invertible.
    - ``K`` and ``E`` are combined, so they must share one floating dtype and one device (checked where they
      are passed in, naming both; cast with ``.to()``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import torch
from kornia.geometry.linalg import inverse_transformation

from mvsblocks.geometry.intrinsics import Scale, scale_intrinsics
from mvsblocks.geometry.intrinsics import pad_intrinsics as pad_intrinsics  # mvsblocks.geometry imports it here
from mvsblocks.validation import (
    DTypeError,
    check_floating,
    check_layout_shape,
    check_like,
    check_nonempty,
    check_rules,
    extrinsics_rules,
    intrinsics_rules,
    projection_rules,
)

__all__ = [
    "Cameras",
    "cameras_from_casmvsnet",
    "cameras_from_projection_matrices",
    "cameras_to_casmvsnet",
    "casmvsnet_projection_matrices",
    "check_casmvsnet_layout",
    "projection_matrices",
    "relative_pose",
    "stage_cameras_from_casmvsnet",
]


def _check_cameras(intrinsics: torch.Tensor, extrinsics: torch.Tensor, names: tuple[str, str]) -> None:
    check_rules(intrinsics_rules(intrinsics, names[0]) + extrinsics_rules(extrinsics, names[1]))


def projection_matrices(intrinsics: torch.Tensor, extrinsics: torch.Tensor) -> torch.Tensor:
    """4×4 projection matrices ``P = pad(K) @ E`` for ``K (..., 3, 3)`` and world→camera ``E (..., 4, 4)``.

    Only the top three rows of ``E`` are used, exactly like CasMVSNet's ``K @ E[:3, :4]``; the bottom
    row of the result is copied from ``E``. Both are validated (one device sync; a value check, see
    :func:`mvsblocks.validation.set_checks`). :func:`cameras_from_projection_matrices` is the inverse.

    Example:
        >>> K = torch.tensor([[100.0, 0, 32], [0, 100, 24], [0, 0, 1]])
        >>> P = projection_matrices(K, torch.eye(4))
        >>> P[:3, :3].equal(K)
        True
    """
    check_layout_shape(intrinsics, "intrinsics", ["*", "3", "3"])
    check_layout_shape(extrinsics, "extrinsics", ["*", "4", "4"])
    check_like(extrinsics, "extrinsics", intrinsics, "intrinsics")
    _check_cameras(intrinsics, extrinsics, ("intrinsics", "extrinsics"))
    return _compose(intrinsics, extrinsics)


def _inverse(extrinsics: torch.Tensor) -> torch.Tensor:  # of rigid (..., 4, 4) transforms: [Rᵀ, -Rᵀt]
    return inverse_transformation(extrinsics.reshape(-1, 4, 4)).reshape(extrinsics.shape)


def _compose(intrinsics: torch.Tensor, extrinsics: torch.Tensor) -> torch.Tensor:
    return torch.cat([intrinsics @ extrinsics[..., :3, :4], extrinsics[..., 3:, :]], dim=-2)


def relative_pose(ref_extrinsics: torch.Tensor, src_extrinsics: torch.Tensor) -> torch.Tensor:
    """The rigid transform ``src_T_ref = E_src @ inv(E_ref)`` that maps reference-camera points to the source.

    Args:
        ref_extrinsics: world→reference ``(..., 4, 4)``, rigid (``inv(R) = Rᵀ``).
        src_extrinsics: world→source ``(..., 4, 4)``.

    Both are validated (finite, invertible, last row ``[0, 0, 0, 1]``; a value check).

    Returns:
        ``src_T_ref (..., 4, 4)``.
    """
    check_layout_shape(ref_extrinsics, "ref_extrinsics", ["*", "4", "4"])
    check_layout_shape(src_extrinsics, "src_extrinsics", ["*", "4", "4"])
    check_like(src_extrinsics, "src_extrinsics", ref_extrinsics, "ref_extrinsics")
    check_rules(extrinsics_rules(ref_extrinsics, "ref_extrinsics") + extrinsics_rules(src_extrinsics, "src_extrinsics"))
    return src_extrinsics @ _inverse(ref_extrinsics)


def check_casmvsnet_layout(proj_matrices: torch.Tensor, name: str = "proj_matrices", check_values: bool = True) -> None:
    """Raise unless ``proj_matrices`` is a valid CasMVSNet stage ``(B, V, 2, 4, 4)`` (shape, dtype, cameras)."""
    check_layout_shape(proj_matrices, name, ["B", "V", "2", "4", "4"])
    check_floating(proj_matrices, name)
    check_nonempty(proj_matrices, name, ["B", "V"])
    if check_values:
        names = (f"{name}[..., 1, :3, :3] (intrinsics)", f"{name}[..., 0, :, :] (extrinsics)")
        _check_cameras(proj_matrices[:, :, 1, :3, :3], proj_matrices[:, :, 0], names)


def casmvsnet_projection_matrices(proj_matrices: torch.Tensor) -> torch.Tensor:
    """Combine the CasMVSNet layout ``(B, V, 2, 4, 4)`` into 4×4 projection matrices ``(B, V, 4, 4)``.

    The cameras in the layout are validated (see :func:`check_casmvsnet_layout`).

    Example:
        >>> layout = torch.eye(4).repeat(1, 2, 2, 1, 1)
        >>> casmvsnet_projection_matrices(layout).shape
        torch.Size([1, 2, 4, 4])
    """
    check_casmvsnet_layout(proj_matrices)
    return _compose(proj_matrices[:, :, 1, :3, :3], proj_matrices[:, :, 0])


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
        """Move or cast both tensors, like :meth:`torch.Tensor.to`; a cast (it may overflow) is validated again."""
        K, E = self.intrinsics.to(*args, **kwargs), self.extrinsics.to(*args, **kwargs)
        if K.dtype == self.intrinsics.dtype and E.dtype == self.extrinsics.dtype:
            return Cameras.unchecked(K, E)
        return Cameras(K, E)

    def scaled(self, scale: Scale, mode: str = "stride") -> Cameras:
        """Cameras for a pyramid level; see :func:`scale_intrinsics`."""
        return Cameras.unchecked(scale_intrinsics(self.intrinsics, scale, mode), self.extrinsics)

    def projection_matrices(self) -> torch.Tensor:
        """``(B, V, 4, 4)`` projection matrices; see :func:`projection_matrices`."""
        return _compose(self.intrinsics, self.extrinsics)

    def relative_poses(self) -> torch.Tensor:
        """``src_T_ref (B, V, 4, 4)`` for every view (identity at view 0)."""
        return self.extrinsics @ _inverse(self.extrinsics[:, :1])

    def centers(self) -> torch.Tensor:
        """Camera centres in world coordinates, ``(B, V, 3)``."""
        rot = self.extrinsics[..., :3, :3]
        trans = self.extrinsics[..., :3, 3:]
        return (-rot.transpose(-1, -2) @ trans).squeeze(-1)

    @classmethod
    def cat(cls, cameras: Sequence[Cameras]) -> Cameras:
        """Several batches of cameras (same ``V``, dtype and device) concatenated along ``B`` (to collate items)."""
        if not cameras or not all(isinstance(c, Cameras) for c in cameras):
            raise DTypeError("`cameras` must be a non-empty sequence of Cameras", argument="cameras")
        K = torch.cat([c.intrinsics for c in cameras])  # raises for another V (torch names the sizes)
        return cls.unchecked(K, torch.cat([c.extrinsics for c in cameras]))

    def select_views(self, index: Sequence[int]) -> Cameras:
        """Cameras for a subset/reordering of views (the first index becomes the reference)."""
        idx = torch.as_tensor(list(index), device=self.intrinsics.device, dtype=torch.long)
        return Cameras.unchecked(self.intrinsics[:, idx], self.extrinsics[:, idx])


def cameras_from_casmvsnet(proj_matrices: torch.Tensor) -> Cameras:
    """Build :class:`Cameras` from one stage of the CasMVSNet layout ``(B, V, 2, 4, 4)`` (validated)."""
    check_casmvsnet_layout(proj_matrices)
    return Cameras.unchecked(proj_matrices[:, :, 1, :3, :3].contiguous(), proj_matrices[:, :, 0].contiguous())


def cameras_from_projection_matrices(proj: torch.Tensor) -> Cameras:
    """The :class:`Cameras` whose :func:`projection_matrices` are ``proj (B, V, 4, 4)`` (validated).

    The inverse of ``pad(K) @ E`` for a rigid ``E``: the RQ decomposition of ``proj[..., :3, :3] = K R``
    with ``K`` upper triangular, positive on its diagonal and scaled to ``K[2, 2] = 1``, then
    ``t = K⁻¹ proj[..., :3, 3]``. A projection known only up to a non-zero scale gives the same cameras.
    Computed in float64, returned in ``proj``'s dtype.

    Raises:
        ShapeError: ``proj`` is not ``(B, V, 4, 4)`` (a CasMVSNet stage names its adapter).
        RangeError: not finite or singular (a value check).

    Example:
        >>> K = torch.tensor([[100.0, 0, 32], [0, 100, 24], [0, 0, 1]]).expand(1, 2, 3, 3)
        >>> E = torch.eye(4).repeat(1, 2, 1, 1); E[0, 1, 0, 3] = -0.5
        >>> cams = cameras_from_projection_matrices(projection_matrices(K, E))
        >>> torch.allclose(cams.intrinsics, K) and torch.allclose(cams.extrinsics, E, atol=1e-6)
        True
    """
    check_layout_shape(proj, "proj", ["B", "V", "4", "4"])
    check_floating(proj, "proj")
    check_nonempty(proj, "proj", ["B", "V"])
    check_rules(projection_rules(proj, "proj")[:2])  # finite and invertible: the last row is not used
    P = proj.double()
    flip = torch.eye(3, dtype=P.dtype, device=P.device).flip(0)
    q, u = torch.linalg.qr((flip @ P[..., :3, :3]).transpose(-1, -2))
    K, R = flip @ u.transpose(-1, -2) @ flip, flip @ q.transpose(-1, -2)  # P[:3, :3] = K R, K upper triangular
    signs = torch.sign(torch.diagonal(K, dim1=-2, dim2=-1))
    K, R = K * signs[..., None, :], R * signs[..., :, None]
    negative = torch.linalg.det(R) < 0  # P given with a negative scale: K R = (-K)(-R)
    K, R = torch.where(negative[..., None, None], -K, K), torch.where(negative[..., None, None], -R, R)
    t = torch.linalg.solve(K, P[..., :3, 3:])
    E = torch.zeros_like(P)
    E[..., :3, :3], E[..., :3, 3:], E[..., 3, 3] = R, t, 1.0
    return Cameras((K / K[..., 2:, 2:]).to(proj.dtype), E.to(proj.dtype))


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
