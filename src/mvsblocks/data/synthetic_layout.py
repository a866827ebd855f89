"""Deprecated: :func:`write_synthetic_scenes` now lives in :mod:`mvsblocks.data.synthetic` (``synthetic/export.py``).

Importing this module emits a ``DeprecationWarning``; it only re-exports the function.
"""

import warnings

from mvsblocks.data.synthetic.export import write_synthetic_scenes

__all__ = ["write_synthetic_scenes"]

warnings.warn(
    "mvsblocks.data.synthetic_layout is deprecated; import write_synthetic_scenes from mvsblocks.data.synthetic",
    DeprecationWarning,
    stacklevel=2,
)
