"""The names of :mod:`mvsblocks.validation` under the private path ``mvsblocks._checks``.

Kept only while modules of the package still import ``mvsblocks._checks``; new code imports
:mod:`mvsblocks.validation`. Same objects, no copies.
"""

from mvsblocks.validation.core import format_shape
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
    "Rule",
    "check_choice",
    "check_dim_size",
    "check_finite",
    "check_floating",
    "check_increasing",
    "check_invertible",
    "check_like",
    "check_nonempty",
    "check_positive",
    "check_positive_int",
    "check_real",
    "check_rules",
    "check_same_shape",
    "check_shape",
    "check_tensor",
    "format_shape",
    "singular",
]
