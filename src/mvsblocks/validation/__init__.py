"""The one place that validates arguments: typed errors, the value-check switch, and the checks.

Every public function validates its arguments with these helpers, so a bad call fails with a typed
error (:class:`ShapeError`, :class:`DTypeError`, :class:`DeviceError`, :class:`RangeError`,
:class:`ChoiceError`, :class:`DataFormatError`; each a ``ValueError`` or ``TypeError``) whose message
names the argument, the expected shape (in the shape letters B, V, C, D, H, W) and what was received.

- :mod:`~mvsblocks.validation.core`: the errors and the switch (:func:`set_checks`, :func:`checks`).
- :mod:`~mvsblocks.validation.tensors`: shape, dtype, device and value checks of tensors.
- :mod:`~mvsblocks.validation.cameras`: the rules of cameras, projection matrices and hypotheses.

Value checks read tensor values (one device synchronisation); :func:`set_checks(False) <set_checks>`
turns them off, as ``kornia`` does. Shape and dtype checks always run.

Example:
    >>> import torch
    >>> from mvsblocks.validation import ShapeError, check_shape
    >>> try:
    ...     check_shape(torch.zeros(2, 3), "depth", ["B", "H", "W"])
    ... except ShapeError as error:
    ...     print(error.argument, error.expected, error.got)
    depth (B, H, W) (2, 3)
"""

from mvsblocks.validation.cameras import (
    MIN_SIZE,
    check_layout_shape,
    depth_values_rules,
    extrinsics_rules,
    hypotheses_rules,
    intrinsics_rules,
    projection_rules,
    validate_sweep_inputs,
)
from mvsblocks.validation.core import (
    ChoiceError,
    DataFormatError,
    DeviceError,
    DTypeError,
    InputError,
    MissingPathError,
    RangeError,
    ShapeError,
    checks,
    checks_enabled,
    format_shape,
    set_checks,
)
from mvsblocks.validation.tensors import (
    Rule,
    check_choice,
    check_dim_size,
    check_finite,
    check_floating,
    check_increasing,
    check_invertible,
    check_like,
    check_nonempty,
    check_positive,
    check_positive_int,
    check_real,
    check_rules,
    check_same_shape,
    check_shape,
    check_tensor,
    singular,
)

__all__ = [
    "MIN_SIZE",
    "ChoiceError",
    "DTypeError",
    "DataFormatError",
    "DeviceError",
    "InputError",
    "MissingPathError",
    "RangeError",
    "Rule",
    "ShapeError",
    "check_choice",
    "check_dim_size",
    "check_finite",
    "check_floating",
    "check_increasing",
    "check_invertible",
    "check_layout_shape",
    "check_like",
    "check_nonempty",
    "check_positive",
    "check_positive_int",
    "check_real",
    "check_rules",
    "check_same_shape",
    "check_shape",
    "check_tensor",
    "checks",
    "checks_enabled",
    "depth_values_rules",
    "extrinsics_rules",
    "format_shape",
    "hypotheses_rules",
    "intrinsics_rules",
    "projection_rules",
    "set_checks",
    "singular",
    "validate_sweep_inputs",
]
