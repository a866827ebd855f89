"""Random draws over one :class:`torch.Generator`, shared by the realistic generator's modules.

Every draw takes one value from the generator in a fixed way, so a scene is a deterministic function of
its seed and of the order of the draws.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Optional

import torch

__all__ = ["Draws", "choice", "uniform"]


def uniform(gen: torch.Generator, low: float, high: float) -> float:
    """A float uniform in ``[low, high)`` (one float64 draw).

    Example:
        >>> 2.0 <= uniform(torch.Generator().manual_seed(0), 2.0, 3.0) < 3.0
        True
    """
    return low + (high - low) * float(torch.rand((), generator=gen, dtype=torch.float64))


def choice(gen: torch.Generator, options: Sequence[Any]) -> Any:
    """One of ``options``, uniformly (one integer draw).

    Example:
        >>> choice(torch.Generator().manual_seed(0), ["a"])
        'a'
    """
    return options[int(torch.randint(0, len(options), (), generator=gen))]


class Draws:
    """The draws of one generator as methods (``uniform``, ``log_uniform``, ``chance``, ``integer``, ``pick``).

    Example:
        >>> draw = Draws(torch.Generator().manual_seed(0))
        >>> 1 <= draw.integer(1, 3) <= 3 and draw.pick(["x", "y"], [1.0, 0.0]) == "x"
        True
    """

    def __init__(self, gen: torch.Generator) -> None:
        self.gen = gen

    def uniform(self, low: float, high: float) -> float:
        """Uniform in ``[low, high)``."""
        return uniform(self.gen, low, high)

    def log_uniform(self, low: float, high: float) -> float:
        """Log-uniform in ``[low, high)``."""
        return math.exp(self.uniform(math.log(low), math.log(high)))

    def chance(self, probability: float) -> bool:
        """True with ``probability``."""
        return self.uniform(0.0, 1.0) < probability

    def integer(self, low: int, high: int) -> int:
        """Uniform in ``[low, high]``."""
        return int(torch.randint(low, high + 1, (), generator=self.gen))

    def pick(self, options: Sequence[Any], weights: Optional[Sequence[float]] = None) -> Any:
        """One of ``options``, with probabilities proportional to ``weights`` (uniform if ``None``)."""
        weights_t = torch.ones(len(options)) if weights is None else torch.as_tensor(weights, dtype=torch.float32)
        return options[int(torch.multinomial(weights_t, 1, generator=self.gen))]
