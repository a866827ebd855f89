"""Naive float64 references of the window matching scores and the guided filter: explicit loops over windows."""

from __future__ import annotations

import torch

FLAT = 1e-4  # the documented flat-window rule: variance <= 1e-4 x mean square (image means subtracted)
TIE = 1e-5  # the documented census rule: darker by more than 1e-5 x the image's RMS intensity


def window_pixels(y: int, x: int, radius: int, height: int, width: int):
    """The pixels of the window centred on (y, x) that lie inside the image."""
    for j in range(max(0, y - radius), min(height, y + radius + 1)):
        for i in range(max(0, x - radius), min(width, x + radius + 1)):
            yield j, i


def zncc(reference: torch.Tensor, source: torch.Tensor, window: int, mask=None) -> torch.Tensor:
    """ZNCC of (C, H, W) images per window, averaged over channels; the window keeps mask-valid pixels."""
    ref = reference.double() - reference.double().mean(dim=(1, 2), keepdim=True)
    src = source.double() - source.double().mean(dim=(1, 2), keepdim=True)
    C, H, W = ref.shape
    valid = torch.ones(H, W, dtype=torch.bool) if mask is None else mask
    out = torch.zeros(H, W, dtype=torch.float64)
    for y in range(H):
        for x in range(W):
            pixels = [(j, i) for j, i in window_pixels(y, x, window // 2, H, W) if valid[j, i]]
            scores = []
            for c in range(C):
                r = torch.stack([ref[c, j, i] for j, i in pixels]) if pixels else torch.zeros(0, dtype=torch.float64)
                s = torch.stack([src[c, j, i] for j, i in pixels]) if pixels else torch.zeros(0, dtype=torch.float64)
                if len(pixels) == 0:
                    scores.append(0.0)
                    continue
                var_r = ((r - r.mean()) ** 2).mean()
                var_s = ((s - s.mean()) ** 2).mean()
                if var_r <= FLAT * (r**2).mean() or var_s <= FLAT * (s**2).mean():
                    scores.append(0.0)
                    continue
                cov = ((r - r.mean()) * (s - s.mean())).mean()
                scores.append(float(cov / (var_r * var_s).sqrt()))
            out[y, x] = sum(scores) / C
    return out


def census_bits(grey: torch.Tensor, y: int, x: int, radius: int):
    """{(dy, dx): neighbour < centre} of the pixels of the window inside the image (centre left out)."""
    H, W = grey.shape
    tie = TIE * float(grey.double().square().mean().sqrt())
    return {
        (j - y, i - x): bool(grey[j, i] < grey[y, x] - tie)
        for j, i in window_pixels(y, x, radius, H, W)
        if (j, i) != (y, x)
    }


def census_distance(reference: torch.Tensor, source: torch.Tensor, window: int, mask=None) -> torch.Tensor:
    """Fraction of differing census bits of (C, H, W) images, over neighbours valid in the mask."""
    ref, src = reference.double().mean(0), source.double().mean(0)
    H, W = ref.shape
    valid = torch.ones(H, W, dtype=torch.bool) if mask is None else mask
    out = torch.zeros(H, W, dtype=torch.float64)
    for y in range(H):
        for x in range(W):
            bits_r, bits_s = census_bits(ref, y, x, window // 2), census_bits(src, y, x, window // 2)
            used = [o for o in bits_r if valid[y + o[0], x + o[1]]]
            if used:
                out[y, x] = sum(bits_r[o] != bits_s[o] for o in used) / len(used)
    return out


def guided_filter(guide: torch.Tensor, src: torch.Tensor, radius: int, eps: float) -> torch.Tensor:
    """He et al.'s guided filter of an (H, W) image with an (H, W) guide, one window at a time."""
    g, p = guide.double(), src.double()
    H, W = g.shape
    a = torch.zeros(H, W, dtype=torch.float64)
    b = torch.zeros(H, W, dtype=torch.float64)
    for y in range(H):
        for x in range(W):
            pixels = list(window_pixels(y, x, radius, H, W))
            wi = torch.stack([g[j, i] for j, i in pixels])
            wp = torch.stack([p[j, i] for j, i in pixels])
            cov = ((wi - wi.mean()) * (wp - wp.mean())).mean()
            a[y, x] = cov / (((wi - wi.mean()) ** 2).mean() + eps)
            b[y, x] = wp.mean() - a[y, x] * wi.mean()
    out = torch.zeros(H, W, dtype=torch.float64)
    for y in range(H):
        for x in range(W):
            windows = list(window_pixels(y, x, radius, H, W))  # the windows that cover (y, x)
            out[y, x] = sum(a[j, i] for j, i in windows) / len(windows) * g[y, x]
            out[y, x] += sum(b[j, i] for j, i in windows) / len(windows)
    return out
