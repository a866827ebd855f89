"""The rules of cameras, projection matrices and depth hypotheses.

Every public entry point that takes cameras (:class:`~mvsblocks.geometry.Cameras`, the projection
helpers, :func:`~mvsblocks.geometry.homography_warp`, :func:`~mvsblocks.cost.cost_volume`,
:class:`~mvsblocks.models.DDRNet`) checks them with these rules, so they all accept and refuse the same
inputs with the same messages:

- intrinsics ``K (..., 3, 3)``: finite, ``fx > 0`` and ``fy > 0``, last row ``[0, 0, 1]``, invertible;
- extrinsics and projection matrices ``(..., 4, 4)``: finite, last row ``[0, 0, 0, 1]``, invertible;
- depth hypotheses: finite and ``> 0``; an initial sweep ``depth_values`` also strictly increasing;
- feature maps: non-empty and at least :data:`MIN_SIZE` pixels on each side (the warp normalises by
  ``W - 1`` and ``H - 1``).

The ``*_rules`` functions return :class:`~mvsblocks.validation.Rule` lists, so a caller can check all
of them with one device synchronisation (:func:`~mvsblocks.validation.check_rules`). They are value
checks: with the checks off (:func:`~mvsblocks.validation.set_checks`) they return no rule and compute
nothing. A CasMVSNet stage tensor ``(B, V, 2, 4, 4)`` passed where 4×4 matrices are
expected, or the reverse, gets an error that names the adapter to call.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch

from mvsblocks.validation.core import ShapeError, checks_enabled
from mvsblocks.validation.tensors import Rule, check_dim_size, check_floating, check_nonempty, check_shape, singular

__all__ = [
    "MIN_SIZE",
    "check_layout_shape",
    "depth_values_rules",
    "extrinsics_rules",
    "hypotheses_rules",
    "intrinsics_rules",
    "projection_rules",
    "validate_sweep_inputs",
]

#: the smallest feature-map height and width the warp and the cost volume accept
MIN_SIZE = 2
_TOL = 1e-6

_TO_MATRICES = (
    "this looks like one stage of the CasMVSNet layout (B, V, 2, 4, 4); convert it with "
    "casmvsnet_projection_matrices(...) for (B, V, 4, 4) projection matrices or cameras_from_casmvsnet(...) "
    "for Cameras"
)
_TO_LAYOUT = (
    "this looks like 4x4 matrices, not the CasMVSNet layout (B, V, 2, 4, 4) ([..., 0] extrinsic, "
    "[..., 1, :3, :3] K); build the layout with cameras_to_casmvsnet(Cameras(K, E)), or pass Cameras"
)


def _hint(x: torch.Tensor, patterns: Sequence[Sequence[str]]) -> str:
    wants_layout = any(tuple(p[-3:]) == ("2", "4", "4") for p in patterns)
    if wants_layout:
        return _TO_LAYOUT if x.dim() >= 2 and tuple(x.shape[-2:]) == (4, 4) else ""
    if all(len(p) == 3 for p in patterns) and x.dim() == 4 and tuple(x.shape[-2:]) == (4, 4):
        return (
            "pass one view's (B, 4, 4) matrices, e.g. proj[:, v] of (B, V, 4, 4) projection matrices, or "
            "casmvsnet_projection_matrices(stage)[:, v] of a CasMVSNet stage (B, V, 2, 4, 4)"
        )
    if x.dim() >= 3 and tuple(x.shape[-3:]) == (2, 4, 4):
        return _TO_MATRICES
    return ""


def check_layout_shape(x: torch.Tensor, name: str, *patterns: Sequence[str]) -> None:
    """:func:`~mvsblocks.validation.check_shape` that names the CasMVSNet adapter when the layouts are mixed up.

    Example:
        >>> check_layout_shape(torch.zeros(1, 3, 2, 4, 4), "proj", ["B", "V", "4", "4"])
        Traceback (most recent call last):
        ...
        mvsblocks.validation.ShapeError: `proj` must have shape (B, V, 4, 4), got (1, 3, 2, 4, 4); this looks ...
    """
    try:
        check_shape(x, name, *patterns)
    except ShapeError as error:
        hint = _hint(x, patterns)
        if not hint:
            raise
        raise ShapeError(f"{error}; {hint}", argument=name, expected=error.expected, got=error.got) from None


def _last_row_off(matrix: torch.Tensor) -> torch.Tensor:
    n = matrix.shape[-1]
    expected = torch.zeros(n, dtype=matrix.dtype, device=matrix.device)
    expected[-1] = 1.0
    return (matrix[..., -1, :] - expected).abs().amax(dim=-1) > _TOL


def _finite(x: torch.Tensor, dims: tuple[int, ...]) -> torch.Tensor:
    return ~torch.isfinite(x).all(dim=dims) if dims else ~torch.isfinite(x)


def intrinsics_rules(intrinsics: torch.Tensor, name: str = "intrinsics") -> list[Rule]:
    """Rules for ``K (..., 3, 3)``: finite, ``fx, fy > 0``, last row ``[0, 0, 1]``, invertible."""
    if not checks_enabled():
        return []
    K = intrinsics.detach()
    return [
        Rule(_finite(K, (-2, -1)), f"`{name}` must be finite, but it contains NaN or inf", name),
        Rule(~((K[..., 0, 0] > 0) & (K[..., 1, 1] > 0)), f"`{name}` must have positive focal lengths fx, fy > 0", name),
        Rule(_last_row_off(K), f"`{name}` must have the last row [0, 0, 1]", name),
        Rule(singular(K), f"`{name}` must be invertible, but a matrix is singular", name),
    ]


def _matrix_rules(matrix: torch.Tensor, name: str) -> list[Rule]:
    if not checks_enabled():
        return []
    M = matrix.detach()
    return [
        Rule(_finite(M, (-2, -1)), f"`{name}` must be finite, but it contains NaN or inf", name),
        Rule(singular(M), f"`{name}` must be invertible, but a matrix is singular", name),
        Rule(_last_row_off(M), f"`{name}` must have the last row [0, 0, 0, 1]", name),
    ]


def extrinsics_rules(extrinsics: torch.Tensor, name: str = "extrinsics") -> list[Rule]:
    """Rules for world→camera ``E (..., 4, 4)``: finite, invertible, last row ``[0, 0, 0, 1]``."""
    return _matrix_rules(extrinsics, name)


def projection_rules(proj: torch.Tensor, name: str = "proj") -> list[Rule]:
    """Rules for projection matrices ``pad(K) @ E (..., 4, 4)``: finite, invertible, last row ``[0, 0, 0, 1]``."""
    return _matrix_rules(proj, name)


def hypotheses_rules(hypotheses: torch.Tensor, name: str = "hypotheses") -> list[Rule]:
    """Rules for depth hypotheses: finite and strictly positive (camera z in front of the reference)."""
    if not checks_enabled():
        return []
    h = hypotheses.detach()
    return [
        Rule(_finite(h, ()), f"`{name}` must be finite, but it contains NaN or inf", name),
        Rule(~(h > 0), f"`{name}` must be strictly positive", name),
    ]


def depth_values_rules(depth_values: torch.Tensor, name: str = "depth_values") -> list[Rule]:
    """Rules for an initial sweep ``(B, D0)``: finite, positive and strictly increasing along ``D0``."""
    if not checks_enabled():
        return []
    d = depth_values.detach()
    return [*hypotheses_rules(d, name), Rule(~(d.diff(dim=-1) > 0), f"`{name}` must be strictly increasing", name)]


def _check_min_size(x: torch.Tensor, name: str, letters: Sequence[str]) -> None:
    check_nonempty(x, name, letters)
    if x.shape[-1] < MIN_SIZE or x.shape[-2] < MIN_SIZE:
        raise ShapeError(
            f"`{name}` must be at least {MIN_SIZE}x{MIN_SIZE} pixels (the warp normalises by W - 1 and H - 1), "
            f"got {'(' + ', '.join(letters) + ')'}={tuple(x.shape)}",
            argument=name,
            expected=f"H, W >= {MIN_SIZE}",
            got=tuple(x.shape),
        )


def validate_sweep_inputs(
    features: tuple[str, torch.Tensor],
    projections: Mapping[str, torch.Tensor],
    hypotheses: tuple[str, torch.Tensor],
    views: bool,
) -> list[Rule]:
    """The shared checks of the warp and the cost volume; raises for shapes and dtypes, returns value rules.

    Args:
        features: ``(name, tensor)``: ``(B, C, H, W)``, or ``(B, V, C, H, W)`` when ``views``.
        projections: name → ``(B, 4, 4)``, or ``(B, V, 4, 4)`` when ``views``.
        hypotheses: ``(name, tensor)``: ``(B, D)`` or ``(B, D, H, W)``.
        views: whether the tensors carry a view dimension ``V``.

    Returns:
        The value rules (finite, invertible, positive hypotheses), for
        :func:`~mvsblocks.validation.check_rules`; none with the checks off.
    """
    feature_name, feats = features
    letters = ["B", "V", "C", "H", "W"] if views else ["B", "C", "H", "W"]
    check_shape(feats, feature_name, letters)
    check_floating(feats, feature_name)
    _check_min_size(feats, feature_name, letters)
    pattern = ["B", "V", "4", "4"] if views else ["B", "4", "4"]
    for name, proj in projections.items():
        check_layout_shape(proj, name, pattern)
        check_floating(proj, name)
        for dim in range(len(pattern) - 2):
            check_dim_size(proj, name, dim, feats.shape[dim], letters[dim], feature_name)
    hyp_name, hyp = hypotheses
    check_shape(hyp, hyp_name, ["B", "D"], ["B", "D", "H", "W"])
    check_floating(hyp, hyp_name)
    check_dim_size(hyp, hyp_name, 0, feats.shape[0], "B", feature_name)
    if hyp.dim() == 4:
        _check_min_size(hyp, hyp_name, ["B", "D", "H", "W"])
    check_nonempty(hyp, hyp_name, ["B", "D", "H", "W"])
    rules = hypotheses_rules(hyp, hyp_name)
    for name, proj in projections.items():
        rules += projection_rules(proj, name)
    return rules
