"""The range variants ``mvsblocks study`` compares: one :class:`DDRNetConfig` change each, one network.

Every variant is the library's DDRNet with the same backbone, hypotheses (48, 32, 8), interval ratios
(4, 2, 1), α = (0.5, 1, 2) and clamping policy; only the next-stage range sampler and the clamp-refined
loss differ:

============  =====================================================================================
name          what it is
============  =====================================================================================
fixed         CasMVSNet's fixed range ``d ± (D_k/2)·r_k·Δ0``, CasMVSNet's loss (β = ())
variance      UCSNet's variance range ``[d − min(d, λσ), d + λσ]``, λ = 1.5, β = ()
rem           DDR-Net's REM range (Eq. 4) without the clamp-refined loss, β = (0, 0)
rem-clamp     REM with the paper's clamp-refined loss, β = (3, 0) (DDR-Net)
rem-soft      REM with the soft (sigmoid-window) clamp, β = (3, 0), window 1 hypothesis spacing
============  =====================================================================================

Example:
    >>> from mvsblocks.models import DDRNetConfig
    >>> variant_config("rem-soft", DDRNetConfig()).soft_temperature
    1.0
    >>> variant_config("fixed", DDRNetConfig()).refined_loss_weights
    ()
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Any, NamedTuple

from mvsblocks.models.config import DDRNetConfig
from mvsblocks.validation import check_choice

__all__ = ["VARIANTS", "Variant", "variant_config"]


class Variant(NamedTuple):
    """One compared variant: its label in tables and figures and its :class:`DDRNetConfig` changes."""

    label: str
    changes: dict[str, Any]


#: name → :class:`Variant`, in the order of the tables
VARIANTS = MappingProxyType(
    {
        "fixed": Variant("CasMVSNet fixed", {"sampler": "fixed", "refined_loss_weights": ()}),
        "variance": Variant("UCSNet variance", {"sampler": "variance", "refined_loss_weights": ()}),
        "rem": Variant("REM, β=(0,0)", {"sampler": "learned", "refined_loss_weights": (0.0, 0.0)}),
        "rem-clamp": Variant("REM + clamp, β=(3,0)", {"sampler": "learned", "refined_loss_weights": (3.0, 0.0)}),
        "rem-soft": Variant(
            "REM + soft clamp, β=(3,0)",
            {"sampler": "learned", "refined_loss_weights": (3.0, 0.0), "soft_temperature": 1.0},
        ),
    }
)


def variant_config(name: str, base: DDRNetConfig) -> DDRNetConfig:
    """``base`` with variant ``name``'s changes applied (``name`` one of :data:`VARIANTS`)."""
    check_choice(name, "variants", tuple(VARIANTS))
    return base.replace(**VARIANTS[name].changes)
