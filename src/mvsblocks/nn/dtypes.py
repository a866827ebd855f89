"""Which dtype a block computes in, so the model can hand every block inputs of its own dtype.

A model made ``.double()``, ``.half()`` or ``.to(torch.bfloat16)`` runs its blocks in that dtype; the
geometry (grids, hypotheses) and the softmax/regression stay in at least float32, as under autocast.
Tensors crossing from one to the other are cast once, at the block's input.
"""

from __future__ import annotations

from typing import Optional

import torch
from torch import nn

__all__ = ["cast_to_module", "parameter_dtype"]


def parameter_dtype(module: nn.Module) -> Optional[torch.dtype]:
    """The dtype of ``module``'s first floating-point parameter (or buffer), ``None`` when it has none.

    Example:
        >>> parameter_dtype(nn.Conv2d(1, 1, 1).double()), parameter_dtype(nn.ReLU())
        (torch.float64, None)
    """
    for tensor in module.parameters():
        if tensor.is_floating_point():
            return tensor.dtype
    for tensor in module.buffers():
        if tensor.is_floating_point():
            return tensor.dtype
    return None


def cast_to_module(x: torch.Tensor, module: nn.Module) -> torch.Tensor:
    """``x`` in the dtype of ``module``'s parameters (unchanged when they agree or ``module`` has none).

    Under autocast the parameters stay float32, so nothing is cast and autocast picks the kernels.

    Example:
        >>> cast_to_module(torch.rand(2), nn.Linear(2, 2).half()).dtype
        torch.float16
    """
    dtype = parameter_dtype(module)
    return x if dtype is None or x.dtype == dtype else x.to(dtype)
