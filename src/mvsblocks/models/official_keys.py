"""The one place where the official DDR-Net / CasMVSNet parameter names meet the library's.

- ``feature.*`` ↔ ``feature.*`` (same FPN layout and names);
- ``cost_regularization.{k}.*`` ↔ ``stages.{k}.regularizer.*``;
- ``REM.{k}.*`` ↔ ``stages.{k}.rem.*``;
- a ``module.`` prefix (checkpoints saved from DistributedDataParallel) is stripped.

Example:
    >>> official_to_library_keys({"module.REM.0.conv0.conv.weight": 1, "cost_regularization.2.prob.weight": 2})
    {'stages.0.rem.conv0.conv.weight': 1, 'stages.2.regularizer.prob.weight': 2}
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

__all__ = ["library_to_official_keys", "official_to_library_keys"]

_TO_LIBRARY = [
    (re.compile(r"^cost_regularization\.(\d+)\."), r"stages.\1.regularizer."),
    (re.compile(r"^REM\.(\d+)\."), r"stages.\1.rem."),
]
_TO_OFFICIAL = [
    (re.compile(r"^stages\.(\d+)\.regularizer\."), r"cost_regularization.\1."),
    (re.compile(r"^stages\.(\d+)\.rem\."), r"REM.\1."),
]


def _rename(state_dict: Mapping[str, Any], rules) -> dict[str, Any]:
    out = {}
    for key, value in state_dict.items():
        for pattern, repl in rules:
            key = pattern.sub(repl, key)
        out[key] = value
    return out


def official_to_library_keys(state_dict: Mapping[str, Any]) -> dict[str, Any]:
    """Rename official keys (``cost_regularization.k``, ``REM.k``, ``module.``) to the library's."""
    stripped = {k[len("module.") :] if k.startswith("module.") else k: v for k, v in state_dict.items()}
    return _rename(stripped, _TO_LIBRARY)


def library_to_official_keys(state_dict: Mapping[str, Any]) -> dict[str, Any]:
    """Rename library keys (``stages.k.regularizer``, ``stages.k.rem``) to the official ones."""
    return _rename(state_dict, _TO_OFFICIAL)
