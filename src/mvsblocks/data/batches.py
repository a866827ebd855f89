"""Batches of the MVS datasets in either camera form, and the adapters between the two.

The datasets (:class:`~mvsblocks.data.MVSDataset`, :class:`~mvsblocks.synthetic.SyntheticMVSDataset`) give
their cameras in one of :data:`CAMERA_FORMS`:

- ``"casmvsnet"`` (the default, the drop-in form): ``item["proj_matrices"]`` is the CasMVSNet dict
  ``{"stage1": (V, 2, 4, 4), ...}``; the default collate of a ``DataLoader`` batches it.
- ``"cameras"``: ``item["cameras"]`` is a :class:`~mvsblocks.geometry.Cameras` with ``B = 1`` at the
  image resolution; batch items with :func:`collate_mvs` (``DataLoader(..., collate_fn=collate_mvs)``),
  which concatenates the cameras along ``B``.

Every block and :class:`~mvsblocks.models.DDRNet` take :class:`Cameras`; :func:`as_casmvsnet` and
:func:`as_cameras` convert a batch at the edge, for code written against the other form.

Example:
    >>> from mvsblocks.synthetic import SyntheticMVSDataset
    >>> ds = SyntheticMVSDataset(2, num_views=2, height=32, width=64, num_depth=8, camera_form="cameras")
    >>> batch = collate_mvs([ds[0], ds[1]])
    >>> batch["cameras"].intrinsics.shape, batch["imgs"].shape
    (torch.Size([2, 2, 3, 3]), torch.Size([2, 2, 3, 32, 64]))
    >>> as_casmvsnet(batch)["proj_matrices"]["stage1"].shape
    torch.Size([2, 2, 2, 4, 4])
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from torch.utils.data import default_collate

from mvsblocks.geometry import Cameras, cameras_to_casmvsnet, stage_cameras_from_casmvsnet

__all__ = ["CAMERA_FORMS", "as_cameras", "as_casmvsnet", "collate_mvs"]

#: the camera forms of the datasets' items: the CasMVSNet dict, or :class:`~mvsblocks.geometry.Cameras`
CAMERA_FORMS = ("casmvsnet", "cameras")


def collate_mvs(items: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The default collate of dataset items, with their :class:`Cameras` concatenated along ``B``.

    Items in the ``"casmvsnet"`` form collate exactly as with :func:`torch.utils.data.default_collate`.
    """
    rest = default_collate([{k: v for k, v in item.items() if not isinstance(v, Cameras)} for item in items])
    for key, value in items[0].items():
        if isinstance(value, Cameras):
            rest[key] = Cameras.cat([item[key] for item in items])
    return rest


def as_casmvsnet(batch: Mapping[str, Any], stage_scales: Sequence[float] = (0.25, 0.5, 1.0)) -> dict[str, Any]:
    """``batch`` with its ``"cameras"`` replaced by the CasMVSNet ``"proj_matrices"`` dict (stride scaling).

    Args:
        batch: a collated batch; one already in the CasMVSNet form is returned as a new dict, unchanged.
        stage_scales: each stage's resolution relative to the image, stage1 first (the datasets' default).
    """
    out = dict(batch)
    if "cameras" in out:
        out["proj_matrices"] = cameras_to_casmvsnet(out.pop("cameras"), stage_scales, mode="stride")
    return out


def as_cameras(batch: Mapping[str, Any]) -> dict[str, Any]:
    """``batch`` with its CasMVSNet ``"proj_matrices"`` replaced by :class:`Cameras` of its last stage.

    The last stage is taken as the image resolution (``stage_scales[-1] = 1``, the CasMVSNet layout);
    a batch already in the ``"cameras"`` form is returned as a new dict, unchanged.

    Raises:
        ShapeError: a stage that is not ``(B, V, 2, 4, 4)`` (e.g. an item's ``(V, 2, 4, 4)``: collate first).
    """
    out = dict(batch)
    if "proj_matrices" in out:
        out["cameras"] = stage_cameras_from_casmvsnet(out.pop("proj_matrices"))[-1]
    return out
