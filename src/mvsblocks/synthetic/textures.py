"""Procedural textures defined in world coordinates, so that every view of a surface agrees.

A :class:`ProceduralTexture` is a sum of sinusoids with random 3-D directions, random phases and
wavelengths drawn log-uniformly in a few octaves. The spectrum is therefore band-limited by
construction (no wavelength below ``scale``), and the incommensurate random frequencies make the
pattern non-periodic, so a plane sweep on raw intensities has a single correct lock.

Convention:
    - Points are world coordinates ``(..., 3)`` in scene units (mm); colours are RGB ``(..., 3)`` in
      ``[0, 1]``.
    - An optional ``footprint (..., 2, 3)`` holds the world displacement of the surface point per pixel
      step in ``u`` and ``v`` (``dX/du``, ``dX/dv``). With it, each sinusoid is attenuated by the
      Fourier transform of a Gaussian pixel filter (``sigma`` pixels), i.e. the texture is analytically
      pre-filtered (anti-aliased) at the pixel's footprint.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Optional, Protocol, runtime_checkable

import torch

from mvsblocks.validation import check_positive_int, check_shape

__all__ = ["ConstantTexture", "ProceduralTexture", "Texture", "make_texture"]

_TWO_PI = 2.0 * math.pi
_CHUNK = 1 << 14  # points per evaluation chunk


@runtime_checkable
class Texture(Protocol):
    """Anything that maps world points ``(..., 3)`` (and an optional footprint) to RGB ``(..., 3)``."""

    def __call__(self, points: torch.Tensor, footprint: Optional[torch.Tensor] = None) -> torch.Tensor:
        """Colours of ``points (..., 3)``; ``footprint (..., 2, 3)`` is ``dX/du, dX/dv`` (may be ignored)."""
        ...


def _check_points(points: torch.Tensor, footprint: Optional[torch.Tensor]) -> None:
    check_shape(points, "points", ["*", "3"])
    if footprint is not None:
        check_shape(footprint, "footprint", ["*", "2", "3"])
        if footprint.shape[:-2] != points.shape[:-1]:
            raise ValueError(
                f"`footprint` must have shape (..., 2, 3) with ... = {tuple(points.shape[:-1])} "
                f"(from `points`), got {tuple(footprint.shape)}"
            )


@dataclass(frozen=True, eq=False)
class ConstantTexture:
    """A texture-less (constant-colour) surface.

    Args:
        color: RGB in ``[0, 1]``.

    Example:
        >>> ConstantTexture((0.2, 0.4, 0.6))(torch.zeros(5, 3)).shape
        torch.Size([5, 3])
    """

    color: tuple[float, float, float] = (0.5, 0.5, 0.5)

    def __post_init__(self) -> None:
        if len(self.color) != 3 or not all(0.0 <= float(c) <= 1.0 for c in self.color):
            raise ValueError(f"`color` must be 3 floats in [0, 1], got {self.color!r}")

    def __call__(self, points: torch.Tensor, footprint: Optional[torch.Tensor] = None) -> torch.Tensor:
        """RGB ``(..., 3)`` float32, the same colour everywhere."""
        _check_points(points, footprint)
        color = torch.tensor(self.color, dtype=torch.float32, device=points.device)
        return color.expand(*points.shape[:-1], 3).clone()


@dataclass(frozen=True, eq=False)
class ProceduralTexture:
    """A band-limited sum of random-direction sinusoids, squashed to ``[0, 1]`` per channel.

    ``rgb_c(X) = mean_c + half_range_c * tanh(gain * s_c(X) / std_c)`` with
    ``s_c(X) = Σ_n a_{n,c} sin(2π k_n·X + φ_n)`` and ``std_c = sqrt(Σ_n a_{n,c}² / 2)``.

    Args:
        frequencies: ``k (N, 3)`` in cycles per scene unit.
        phases: ``φ (N,)`` in radians.
        amplitudes: ``a (N, 3)`` per sinusoid and channel.
        mean: ``(3,)`` base colour.
        half_range: ``(3,)`` colour excursion; keep ``mean ± half_range`` inside ``[0, 1]``.
        gain: contrast of the ``tanh`` squashing (1 ≈ Gaussian-looking, larger = more binary).
        sigma: pixel-filter standard deviation (pixels) used when a footprint is given.

    Convention:
        Points are world coordinates; see the module docstring for the footprint.

    Example:
        >>> tex = make_texture(seed=0, scale=4.0)
        >>> rgb = tex(torch.rand(10, 3) * 100)
        >>> rgb.shape, bool(((rgb >= 0) & (rgb <= 1)).all())
        (torch.Size([10, 3]), True)
    """

    frequencies: torch.Tensor
    phases: torch.Tensor
    amplitudes: torch.Tensor
    mean: torch.Tensor
    half_range: torch.Tensor
    gain: float = 1.5
    sigma: float = 0.5

    def __post_init__(self) -> None:
        check_shape(self.frequencies, "frequencies", ["N", "3"])
        check_shape(self.phases, "phases", [str(self.frequencies.shape[0])])
        check_shape(self.amplitudes, "amplitudes", [str(self.frequencies.shape[0]), "3"])
        check_shape(self.mean, "mean", ["3"])
        check_shape(self.half_range, "half_range", ["3"])
        low, high = self.mean - self.half_range, self.mean + self.half_range
        if bool((low < -1e-6).any()) or bool((high > 1 + 1e-6).any()) or bool((self.half_range < 0).any()):
            raise ValueError("`mean ± half_range` must lie inside [0, 1] with `half_range` >= 0")

    @property
    def min_wavelength(self) -> float:
        """The shortest wavelength in scene units (the band limit)."""
        return float(1.0 / self.frequencies.norm(dim=-1).max())

    def __call__(self, points: torch.Tensor, footprint: Optional[torch.Tensor] = None) -> torch.Tensor:
        """RGB ``(..., 3)`` float32 in ``[0, 1]`` at world ``points (..., 3)``.

        Args:
            points: world points ``(..., 3)``.
            footprint: optional ``(..., 2, 3)`` world displacement per pixel step (``dX/du``, ``dX/dv``);
                when given the texture is pre-filtered with a Gaussian of ``sigma`` pixels.
        """
        _check_points(points, footprint)
        flat = points.reshape(-1, 3).to(torch.float32)
        flat_footprint = None if footprint is None else footprint.reshape(-1, 2, 3).to(torch.float32)
        # chunks keep the (P, N) temporaries small and cache-resident
        chunks = [
            self._evaluate(
                flat[start : start + _CHUNK],
                None if flat_footprint is None else flat_footprint[start : start + _CHUNK],
            )
            for start in range(0, flat.shape[0], _CHUNK)
        ]
        rgb = torch.cat(chunks, dim=0) if chunks else flat.new_zeros(0, 3)
        return rgb.reshape(*points.shape[:-1], 3)

    def _evaluate(self, points: torch.Tensor, footprint: Optional[torch.Tensor]) -> torch.Tensor:
        """RGB ``(P, 3)`` of flat float32 ``points (P, 3)`` and optional ``footprint (P, 2, 3)``."""
        device = points.device
        freq = self.frequencies.to(device=device, dtype=torch.float32)
        amplitudes = self.amplitudes.to(device=device, dtype=torch.float32)
        waves = torch.sin(torch.addmm(self.phases.to(device, torch.float32), points, freq.T, alpha=_TWO_PI))
        if footprint is not None:
            waves = waves.mul_(self._attenuation(footprint, freq))
        std = (0.5 * amplitudes.square().sum(dim=0)).sqrt().clamp_min(1e-12)
        signal = torch.tanh((waves @ amplitudes) * (self.gain / std))
        rgb = self.mean.to(device, torch.float32) + self.half_range.to(device, torch.float32) * signal
        return rgb.clamp_(0.0, 1.0)

    def _attenuation(self, footprint: torch.Tensor, freq: torch.Tensor) -> torch.Tensor:
        """Gaussian pixel-filter response ``exp(-2π² σ² |J^T k|²)`` per point and sinusoid, ``(P, N)``.

        ``|J^T k|² = k^T (J_u J_u^T + J_v J_v^T) k`` is evaluated as one ``(P, 9) @ (9, N)`` product.
        """
        gram = torch.einsum("pai,paj->pij", footprint, footprint).reshape(-1, 9)
        outer = torch.einsum("ni,nj->ijn", freq, freq).reshape(9, -1)
        scale = -2.0 * math.pi**2 * self.sigma**2
        return torch.exp((gram @ outer).mul_(scale))


def make_texture(
    seed: int = 0,
    *,
    scale: float = 3.0,
    contrast: float = 1.0,
    octaves: int = 4,
    waves_per_octave: int = 12,
    lacunarity: float = 2.0,
    persistence: float = 0.7,
    colorfulness: float = 0.5,
    color: Optional[Sequence[float]] = None,
    gain: float = 1.5,
) -> ProceduralTexture:
    """A random multi-scale :class:`ProceduralTexture`, deterministic in ``seed``.

    Args:
        seed: random seed (a private :class:`torch.Generator` is used).
        scale: the shortest wavelength in scene units (mm). Choose about 6 pixel footprints
            (``depth / focal``) of the finest view so that features are a few pixels wide and well sampled.
        contrast: ``0`` (flat) ... ``1`` (full ``[0, 1]`` range around the base colour).
        octaves: number of octaves; octave ``k`` spans wavelengths ``scale * lacunarity**[k, k+1]``.
        waves_per_octave: sinusoids per octave.
        lacunarity: wavelength ratio between octaves (> 1).
        persistence: amplitude ratio from one octave to the next coarser one (fine detail dominates).
        colorfulness: ``0`` grey-level pattern ... ``1`` strongly decorrelated channels.
        color: base RGB in ``[0, 1]``; random in ``[0.35, 0.65]`` if ``None``.
        gain: ``tanh`` gain, see :class:`ProceduralTexture`.

    Returns:
        The texture.

    Example:
        >>> tex = make_texture(seed=3, scale=2.0, contrast=0.5)
        >>> round(tex.min_wavelength, 3) >= 2.0
        True
    """
    check_positive_int(octaves, "octaves")
    check_positive_int(waves_per_octave, "waves_per_octave")
    if not scale > 0:
        raise ValueError(f"`scale` must be > 0 (shortest wavelength, scene units), got {scale!r}")
    if not 0.0 <= contrast <= 1.0:
        raise ValueError(f"`contrast` must be in [0, 1], got {contrast!r}")
    if not lacunarity > 1.0:
        raise ValueError(f"`lacunarity` must be > 1, got {lacunarity!r}")
    if not 0.0 <= colorfulness <= 1.0:
        raise ValueError(f"`colorfulness` must be in [0, 1], got {colorfulness!r}")
    gen = torch.Generator().manual_seed(int(seed))
    count = octaves * waves_per_octave
    octave = torch.arange(octaves, dtype=torch.float64).repeat_interleave(waves_per_octave)
    log_wavelength = math.log(scale) + (octave + torch.rand(count, generator=gen, dtype=torch.float64)) * math.log(
        lacunarity
    )
    directions = torch.nn.functional.normalize(torch.randn(count, 3, generator=gen, dtype=torch.float64), dim=-1)
    frequencies = directions / log_wavelength.exp()[:, None]
    phases = torch.rand(count, generator=gen, dtype=torch.float64) * _TWO_PI
    chroma = 1.0 + colorfulness * (2.0 * torch.rand(count, 3, generator=gen, dtype=torch.float64) - 1.0)
    amplitudes = (persistence**octave)[:, None] * chroma
    if color is None:
        mean = 0.35 + 0.3 * torch.rand(3, generator=gen, dtype=torch.float64)
    else:
        mean = torch.as_tensor(color, dtype=torch.float64)
        check_shape(mean, "color", ["3"])
        if bool((mean < 0).any()) or bool((mean > 1).any()):
            raise ValueError(f"`color` must lie in [0, 1], got {color!r}")
    half_range = contrast * torch.minimum(mean, 1.0 - mean)
    return ProceduralTexture(
        frequencies=frequencies.float(),
        phases=phases.float(),
        amplitudes=amplitudes.float(),
        mean=mean.float(),
        half_range=half_range.float(),
        gain=gain,
    )
