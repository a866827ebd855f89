"""Camera rigs built by hand for the tests (independent of the code under test)."""

from __future__ import annotations

import torch


def intrinsics(f: float, cx: float, cy: float) -> torch.Tensor:
    return torch.tensor([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]], dtype=torch.float64)


def translation(tx: float = 0.0, ty: float = 0.0, tz: float = 0.0) -> torch.Tensor:
    E = torch.eye(4, dtype=torch.float64)
    E[:3, 3] = torch.tensor([tx, ty, tz], dtype=torch.float64)
    return E


def rotation_y(angle: float) -> torch.Tensor:
    c, s = torch.cos(torch.tensor(angle, dtype=torch.float64)), torch.sin(torch.tensor(angle, dtype=torch.float64))
    E = torch.eye(4, dtype=torch.float64)
    E[0, 0], E[0, 2], E[2, 0], E[2, 2] = c, s, -s, c
    return E


def proj(K: torch.Tensor, E: torch.Tensor) -> torch.Tensor:
    """Reference construction of pad(K) @ E written out independently of the library."""
    P = torch.eye(4, dtype=K.dtype)
    P[:3, :3] = K
    return P @ E
