"""Knobs of the realistic generator and the named conditions of the evaluation panel.

:class:`Realism` holds every probability and range the realistic generator draws from;
:class:`RealismMix` draws, per scene, one of several :class:`Realism` by weight;
:data:`CONDITIONS` names the panel's conditions, each a :class:`Realism` that stresses one difficulty.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from itertools import accumulate
from typing import Union

import torch

from mvsblocks.synthetic.capture_rigs import RIG_KINDS, TRAIN_RIGS
from mvsblocks.validation import check_positive_int

__all__ = ["CONDITIONS", "SCENE_PRESETS", "Realism", "RealismMix", "condition"]


def _check_share(value: float, name: str) -> None:
    if not 0.0 <= float(value) <= 1.0:
        raise ValueError(f"`{name}` must be in [0, 1], got {value!r}")


def _check_span(span: tuple[float, float], name: str) -> None:
    if len(span) != 2 or not 0 < float(span[0]) <= float(span[1]):
        raise ValueError(f"`{name}` must be (low, high) with 0 < low <= high, got {span!r}")


@dataclass(frozen=True)
class Realism:
    """What a realistic scene draws from.

    Args:
        objects: ``(min, max)`` objects in front of the background.
        thin: share of objects that are thin poles or slabs.
        textureless: share of surfaces that are (nearly) texture-less.
        low_contrast: share of textured surfaces with low contrast.
        flat_patches: chance that a surface holds a texture-less patch.
        repetitive_patches: chance that a surface holds a patch of stripes.
        specular: share of glossy (Blinn–Phong) surfaces.
        specular_strength: ``(low, high)`` highlight strength of glossy surfaces.
        shadows: the most cast-shadow bands.
        low_light: chance that the capture is dark (low exposure, amplified noise).
        noisy: chance that the capture is noisy (strong sensor noise, low JPEG quality).
        camera_effects: apply per-view camera effects (exposure, white balance, noise, blur, JPEG ...);
            False renders the shaded radiance as is (with auto exposure only).
        rigs: the rig kinds to draw from (:data:`~.capture_rigs.RIG_KINDS`).
        baseline: ``(low, high)`` baseline over target distance of line-like rigs.
        angle: ``(low, high)`` largest angle (degrees) of arc and orbit rigs.
        far_background: ``(low, high)`` background depth over target distance.
        fov: ``(low, high)`` horizontal field of view, degrees.
        distance: ``(low, high)`` target distance (scene units, mm). The network is scale-equivariant (its
            ranges are multiples of the initial plane interval), so only the loss, which is in scene units,
            sees the absolute scale; DTU-like distances keep it comparable from item to item.
    """

    objects: tuple[int, int] = (6, 20)
    thin: float = 0.2
    textureless: float = 0.12
    low_contrast: float = 0.15
    flat_patches: float = 0.35
    repetitive_patches: float = 0.12
    specular: float = 0.3
    specular_strength: tuple[float, float] = (0.15, 0.7)
    shadows: int = 2
    low_light: float = 0.1
    noisy: float = 0.1
    camera_effects: bool = True
    rigs: tuple[str, ...] = TRAIN_RIGS
    baseline: tuple[float, float] = (0.03, 0.2)
    angle: tuple[float, float] = (6.0, 20.0)
    far_background: tuple[float, float] = (1.3, 3.0)
    fov: tuple[float, float] = (40.0, 80.0)
    distance: tuple[float, float] = (450.0, 1200.0)

    def __post_init__(self) -> None:
        check_positive_int(self.objects[0], "objects[0]", 0)
        check_positive_int(self.objects[1], "objects[1]", self.objects[0])
        check_positive_int(self.shadows, "shadows", 0)
        for name in ("thin", "textureless", "low_contrast", "flat_patches", "repetitive_patches"):
            _check_share(getattr(self, name), name)
        for name in ("specular", "low_light", "noisy"):
            _check_share(getattr(self, name), name)
        for name in ("specular_strength", "baseline", "angle", "far_background", "fov", "distance"):
            _check_span(getattr(self, name), name)
        if not self.rigs or any(kind not in RIG_KINDS for kind in self.rigs):
            raise ValueError(f"`rigs` must be a non-empty subset of {RIG_KINDS}, got {self.rigs!r}")
        if not float(self.fov[1]) < 150:
            raise ValueError(f"`fov` must stay below 150 degrees, got {self.fov!r}")
        if float(self.far_background[0]) < 1.0:
            raise ValueError(f"`far_background` must be >= 1 (behind the target), got {self.far_background!r}")

    def pick(self, seed: int) -> Realism:
        """The knobs of the scene of ``seed``: always ``self`` (see :meth:`RealismMix.pick`)."""
        return self


@dataclass(frozen=True)
class RealismMix:
    """A mixture of :class:`Realism`: each scene draws one part with probability proportional to its weight.

    Args:
        parts: the :class:`Realism` to draw from (at least one).
        weights: one positive weight per part.

    The draw depends only on the scene's seed (through its own generator), so a scene of a mix equals the
    scene of the same seed made with the part it drew.

    Example:
        >>> mix = RealismMix((Realism(), Realism(specular=1.0)), (3.0, 1.0))
        >>> mix.pick(5) == mix.pick(5), mix.pick(5) in mix.parts
        (True, True)
    """

    parts: tuple[Realism, ...]
    weights: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "parts", tuple(self.parts))
        object.__setattr__(self, "weights", tuple(float(w) for w in self.weights))
        if not self.parts or not all(isinstance(part, Realism) for part in self.parts):
            raise ValueError(f"`parts` must be a non-empty tuple of Realism, got {self.parts!r}")
        if len(self.weights) != len(self.parts):
            raise ValueError(f"`weights` must hold one weight per part ({len(self.parts)}), got {len(self.weights)}")
        if not all(math.isfinite(w) and w > 0 for w in self.weights):
            raise ValueError(f"`weights` must be finite and positive, got {self.weights!r}")

    @property
    def rigs(self) -> tuple[str, ...]:
        """Every rig kind some part draws from, in first-seen order."""
        return tuple(dict.fromkeys(kind for part in self.parts for kind in part.rigs))

    def pick(self, seed: int) -> Realism:
        """The part that the scene of ``seed`` draws (deterministic in ``seed``)."""
        gen = torch.Generator().manual_seed(int(seed) ^ 0x31C5)
        u = float(torch.rand((), generator=gen, dtype=torch.float64)) * sum(self.weights)
        for part, cumulative in zip(self.parts, accumulate(self.weights)):
            if u < cumulative:
                return part
        return self.parts[-1]


_BASE = Realism()
#: The panel's conditions: one difficulty each, on otherwise mixed scenes.
CONDITIONS = {
    "mixed": _BASE,
    "textureless": dataclasses.replace(_BASE, textureless=0.6, low_contrast=0.5, flat_patches=0.9),
    "specular": dataclasses.replace(_BASE, specular=1.0, specular_strength=(0.5, 1.0)),
    "stereo": dataclasses.replace(_BASE, rigs=("stereo",)),
    "wide_baseline": dataclasses.replace(_BASE, rigs=("orbit", "arc"), angle=(25.0, 40.0), baseline=(0.3, 0.5)),
    "far_range": dataclasses.replace(_BASE, baseline=(0.01, 0.03), angle=(2.0, 5.0), far_background=(3.0, 8.0)),
    "low_light": dataclasses.replace(_BASE, low_light=1.0),
    "noise": dataclasses.replace(_BASE, noisy=1.0),
}


_BROAD = dataclasses.replace(
    _BASE,
    baseline=(0.01, 0.5),
    angle=(3.0, 40.0),
    far_background=(1.3, 8.0),
    specular=0.45,
    specular_strength=(0.15, 1.0),
)

# realistic-broad and its wide, far and glossy ends
_HARD_PARTS = (
    _BROAD,
    dataclasses.replace(_BROAD, rigs=("arc", "line"), angle=(20.0, 40.0), baseline=(0.25, 0.5)),
    dataclasses.replace(_BROAD, baseline=(0.01, 0.04), angle=(2.0, 6.0), far_background=(3.0, 8.0)),
    dataclasses.replace(_BROAD, specular=1.0, specular_strength=(0.4, 1.0)),
)

#: The training distributions ``mvsblocks train --scenes`` names: ``realistic`` (the defaults);
#: ``realistic-wide``, which adds smaller baselines (down to 1 % of the distance), smaller arcs (3°) and farther
#: backgrounds (up to 6× the distance), i.e. the far-range end of the panel; ``realistic-full``, which also
#: takes arcs up to 40° and backgrounds up to 8× the distance (the orbit rig stays held out);
#: ``realistic-broad``, which also takes line baselines up to 50 % of the distance and more glossy surfaces
#: (45 %) with highlights up to full strength, so that its draws span the panel's ranges;
#: ``realistic-hard``, a :class:`RealismMix` that draws ``realistic-broad`` for 40 % of the scenes and, for
#: 20 % each, the hard ends of its spans: wide arcs and lines (20-40°, 25-50 % of the distance), far ranges
#: (1-4 % baselines, 2-6° arcs, i.e. below broad's 3°, backgrounds 3-8× the distance) and glossy scenes
#: (every surface, highlights 0.4-1); and ``realistic-hard-wide``, the same four parts drawn 30/40/15/15 %, so that
#: wide arcs and lines are twice as frequent.
SCENE_PRESETS: dict[str, Union[Realism, RealismMix]] = {
    "realistic": _BASE,
    "realistic-wide": dataclasses.replace(_BASE, baseline=(0.01, 0.2), angle=(3.0, 20.0), far_background=(1.3, 6.0)),
    "realistic-full": dataclasses.replace(_BASE, baseline=(0.01, 0.3), angle=(3.0, 40.0), far_background=(1.3, 8.0)),
    "realistic-broad": _BROAD,
    "realistic-hard": RealismMix(_HARD_PARTS, (0.4, 0.2, 0.2, 0.2)),
    "realistic-hard-wide": RealismMix(_HARD_PARTS, (0.3, 0.4, 0.15, 0.15)),
}


def condition(name: str) -> Realism:
    """The :class:`Realism` of panel condition ``name`` (one of :data:`CONDITIONS`).

    Example:
        >>> condition("stereo").rigs
        ('stereo',)
    """
    if name not in CONDITIONS:
        raise ValueError(f"`condition` must be one of {tuple(CONDITIONS)}, got {name!r}")
    return CONDITIONS[name]
