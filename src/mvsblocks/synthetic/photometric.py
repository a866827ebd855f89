"""Per-view camera effects on rendered radiance: exposure, white balance, vignetting, blur, noise, gamma, JPEG.

Each view of a real capture has its own exposure, white balance and noise; a matching cost that
compares raw intensities breaks on them. These effects change only the images, never the geometry.

Convention:
    The pipeline on linear radiance ``x (3, H, W)`` is, in order:
    ``x · exposure · white_balance_c`` → vignetting ``· (1 - vignetting · r²)`` (``r`` = distance from the
    image centre over the half diagonal) → Gaussian blur of ``blur`` pixels → shot and read noise
    ``x + N(0, shot · x + read²)`` → clamp to ``[0, 1]`` → display gamma ``x^(1 / gamma)`` → JPEG at
    ``jpeg_quality`` (``None``: none). Noise is drawn from the generator given to
    :func:`apply_camera_effects`, so a view is reproducible from its seed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch
from kornia.enhance import jpeg_codec_differentiable
from kornia.filters import gaussian_blur2d

from mvsblocks.synthetic.draws import uniform
from mvsblocks.validation import check_shape

__all__ = ["CameraEffects", "apply_camera_effects", "random_camera_effects"]


@dataclass(frozen=True)
class CameraEffects:
    """One view's camera effects (see the module docstring for the order).

    Args:
        exposure: gain on linear radiance (> 0).
        white_balance: per-channel gains ``(r, g, b)``, each > 0.
        vignetting: fall-off at the corners, in ``[0, 1)``.
        blur: Gaussian blur sigma in pixels (0: none).
        shot_noise: variance of the signal-dependent noise per unit of signal (>= 0).
        read_noise: standard deviation of the signal-independent noise (>= 0).
        gamma: display gamma (> 0; 1 keeps linear values).
        jpeg_quality: JPEG quality in ``[1, 100]``, or ``None`` for no compression.

    Example:
        >>> effects = CameraEffects(exposure=0.5)
        >>> out = apply_camera_effects(torch.full((3, 8, 8), 0.8), effects, torch.Generator().manual_seed(0))
        >>> round(float(out.mean()), 3)
        0.4
    """

    exposure: float = 1.0
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)
    vignetting: float = 0.0
    blur: float = 0.0
    shot_noise: float = 0.0
    read_noise: float = 0.0
    gamma: float = 1.0
    jpeg_quality: Optional[int] = None

    def __post_init__(self) -> None:
        if not float(self.exposure) > 0:
            raise ValueError(f"`exposure` must be > 0, got {self.exposure!r}")
        if len(self.white_balance) != 3 or not all(float(g) > 0 for g in self.white_balance):
            raise ValueError(f"`white_balance` must be 3 gains > 0, got {self.white_balance!r}")
        if not 0.0 <= float(self.vignetting) < 1.0:
            raise ValueError(f"`vignetting` must be in [0, 1), got {self.vignetting!r}")
        for name in ("blur", "shot_noise", "read_noise"):
            if not float(getattr(self, name)) >= 0:
                raise ValueError(f"`{name}` must be >= 0, got {getattr(self, name)!r}")
        if not float(self.gamma) > 0:
            raise ValueError(f"`gamma` must be > 0, got {self.gamma!r}")
        if self.jpeg_quality is not None and not (isinstance(self.jpeg_quality, int) and 1 <= self.jpeg_quality <= 100):
            raise ValueError(f"`jpeg_quality` must be an int in [1, 100] or None, got {self.jpeg_quality!r}")


def random_camera_effects(gen: torch.Generator, *, low_light: bool = False, noisy: bool = False) -> CameraEffects:
    """Effects drawn for one view: mild by default, dark and amplified (``low_light``) or noisy (``noisy``).

    ``low_light`` lowers the exposure (0.15-0.35) and raises the noise, ``noisy`` adds strong sensor noise
    and low JPEG qualities; the defaults vary exposure by -20/+25 %, white balance by ±8 %, and draw small
    blur, noise, vignetting and JPEG at qualities 60-95 most of the time.
    """
    exposure = uniform(gen, 0.15, 0.35) if low_light else uniform(gen, 0.8, 1.25)
    white_balance = tuple(uniform(gen, 0.92, 1.08) for _ in range(3))
    read = uniform(gen, 0.0, 0.012)
    shot = uniform(gen, 0.0, 0.004)
    if low_light:
        read, shot = read + uniform(gen, 0.008, 0.02), shot + uniform(gen, 0.002, 0.006)
    if noisy:
        read, shot = read + uniform(gen, 0.02, 0.05), shot + uniform(gen, 0.004, 0.012)
    blur = uniform(gen, 0.0, 0.9) if uniform(gen, 0, 1) < 0.5 else 0.0
    jpeg = None
    if noisy or uniform(gen, 0, 1) < 0.6:
        jpeg = round(uniform(gen, 25, 60) if noisy else uniform(gen, 60, 95))
    return CameraEffects(
        exposure=exposure,
        white_balance=white_balance,  # type: ignore[arg-type]
        vignetting=uniform(gen, 0.0, 0.35),
        blur=blur,
        shot_noise=shot,
        read_noise=read,
        gamma=uniform(gen, 0.9, 1.15),
        jpeg_quality=jpeg,
    )


def _vignette(height: int, width: int, strength: float) -> torch.Tensor:
    v = torch.arange(height, dtype=torch.float32) - (height - 1) / 2
    u = torch.arange(width, dtype=torch.float32) - (width - 1) / 2
    radius2 = (u[None, :] ** 2 + v[:, None] ** 2) / ((height / 2) ** 2 + (width / 2) ** 2)
    return 1.0 - strength * radius2


def apply_camera_effects(radiance: torch.Tensor, effects: CameraEffects, gen: torch.Generator) -> torch.Tensor:
    """The displayed image ``(3, H, W)`` float32 in ``[0, 1]`` of linear ``radiance (3, H, W)``.

    Args:
        radiance: ``(3, H, W)`` non-negative linear values (1 = white at exposure 1).
        effects: the :class:`CameraEffects`.
        gen: the noise generator.
    """
    check_shape(radiance, "radiance", ["3", "H", "W"])
    height, width = radiance.shape[-2:]
    gains = torch.tensor(effects.white_balance, dtype=torch.float32)[:, None, None] * effects.exposure
    x = radiance.to(torch.float32).clamp_min(0.0) * gains
    if effects.vignetting > 0:
        x = x * _vignette(height, width, effects.vignetting)
    if effects.blur > 0.05:
        size = 2 * int(3 * effects.blur + 0.5) + 1
        x = gaussian_blur2d(x[None], (size, size), (effects.blur, effects.blur), border_type="replicate")[0]
    if effects.shot_noise > 0 or effects.read_noise > 0:
        std = (effects.shot_noise * x.clamp_min(0.0) + effects.read_noise**2).sqrt()
        x = x + std * torch.randn(x.shape, generator=gen)
    x = x.clamp(0.0, 1.0)
    if effects.gamma != 1.0:
        x = x.pow(1.0 / effects.gamma)
    if effects.jpeg_quality is not None:
        quality = torch.tensor([float(effects.jpeg_quality)])
        x = jpeg_codec_differentiable(x[None], quality)[0]
    return x.clamp(0.0, 1.0).contiguous()
