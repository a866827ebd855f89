"""The photometric confidence of the official CasMVSNet / DDR-Net code.

Convention:
    ``probability (B, D, H, W)`` sums to 1 over ``D``; the confidence is ``(B, H, W)``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from mvsblocks.validation import check_floating, check_shape

__all__ = ["photometric_confidence"]


def photometric_confidence(probability: torch.Tensor) -> torch.Tensor:
    """The official CasMVSNet/DDR-Net photometric confidence.

    With ``j = floor(Σ_j P_j · j)`` clamped to ``[0, D-1]``, it is the probability mass
    ``P_{j-1} + P_j + P_{j+1} + P_{j+2}``, where terms outside ``[0, D-1]`` count as 0.

    Args:
        probability: ``(B, D, H, W)``.

    Returns:
        Confidence ``(B, H, W)`` in ``[0, 1]`` (no gradient).

    Example:
        >>> p = torch.zeros(1, 6, 1, 1); p[:, 0] = 0.5; p[:, 3] = 0.5  # expected index 1.5 -> j = 1
        >>> photometric_confidence(p).flatten()
        tensor([1.])
    """
    check_shape(probability, "probability", ["B", "D", "H", "W"])
    check_floating(probability, "probability")
    with torch.no_grad():
        D = probability.shape[1]
        index = torch.arange(D, device=probability.device, dtype=probability.dtype).view(1, D, 1, 1)
        j = torch.sum(probability * index, dim=1).long().clamp(0, D - 1).unsqueeze(1)  # (B, 1, H, W)
        padded = F.pad(probability, (0, 0, 0, 0, 1, 2))  # index i of `padded` is P_{i-1}
        mass = sum(torch.gather(padded, 1, j + offset) for offset in range(4))
        return mass.squeeze(1)
