"""The arguments every cost-volume entry point shares: the cameras' two forms and the ``groups`` rule."""

from __future__ import annotations

from typing import Optional, Union

import torch

from mvsblocks.geometry.cameras import Cameras
from mvsblocks.validation import check_positive_int

__all__ = ["ProjectionLike", "as_projection_matrices", "check_groups"]

#: the cameras of a cost volume: ``(B, V, 4, 4)`` projection matrices or :class:`Cameras` of the ``V`` views
ProjectionLike = Union[torch.Tensor, Cameras]


def as_projection_matrices(proj: ProjectionLike) -> torch.Tensor:
    """``(B, V, 4, 4)`` projection matrices ``pad(K) @ E`` from :class:`Cameras` (a tensor is returned as is).

    Example:
        >>> K = torch.tensor([[40.0, 0, 15.5], [0, 40, 11.5], [0, 0, 1]]).expand(1, 2, 3, 3)
        >>> as_projection_matrices(Cameras(K, torch.eye(4).repeat(1, 2, 1, 1))).shape
        torch.Size([1, 2, 4, 4])
    """
    return proj.projection_matrices() if isinstance(proj, Cameras) else proj


def check_groups(aggregation: str, groups: Optional[int]) -> None:
    """``groups`` is a positive int for group-wise correlation and absent for every other aggregation.

    Raises:
        ValueError: ``groups`` missing or not positive for group-wise correlation, or given for another
            aggregation (where it would be silently ignored).

    Example:
        >>> check_groups("groupwise_correlation", 4)
        >>> try:
        ...     check_groups("variance", 4)
        ... except ValueError as error:
        ...     print(str(error)[:60])
        `groups` applies to aggregation='groupwise_correlation' only
    """
    if aggregation == "groupwise_correlation":
        check_positive_int(groups, "groups")
    elif groups is not None:
        raise ValueError(
            f"`groups` applies to aggregation='groupwise_correlation' only, got groups={groups!r} "
            f"with aggregation={aggregation!r}: leave it out"
        )
