"""Box and guided filters against naive window loops, and their invariants."""

import pytest
import torch

from mvsblocks.baselines import GuidedFilter, box_filter, guided_filter, masked_box_filter
from tests.baselines import naive


def _naive_box(x: torch.Tensor, radius: int, weights=None) -> torch.Tensor:
    H, W = x.shape
    w = torch.ones_like(x) if weights is None else weights
    out = torch.zeros_like(x)
    for y in range(H):
        for i in range(W):
            pixels = list(naive.window_pixels(y, i, radius, H, W))
            total = sum(float(w[p]) for p in pixels)
            out[y, i] = sum(float(w[p] * x[p]) for p in pixels) / total if total else 0.0
    return out


@pytest.mark.parametrize("radius", [0, 1, 3])
def test_box_filter_is_the_mean_over_the_window_inside_the_image(radius):
    x = torch.rand(2, 3, 7, 9, dtype=torch.float64)
    expected = torch.stack([torch.stack([_naive_box(x[b, c], radius) for c in range(3)]) for b in range(2)])
    torch.testing.assert_close(box_filter(x, radius), expected)


def test_masked_box_filter_leaves_zero_weights_out():
    x, w = torch.rand(1, 6, 8, dtype=torch.float64), (torch.rand(1, 6, 8) > 0.5).double()
    w[0, :, :2] = 0.0  # a band with no valid pixel in some windows
    torch.testing.assert_close(masked_box_filter(x, w, 1)[0], _naive_box(x[0], 1, w[0]))


@pytest.mark.parametrize(("radius", "eps"), [(1, 1e-3), (2, 1e-2), (3, 0.5)])
def test_guided_filter_equals_the_naive_per_window_filter(radius, eps):
    guide = torch.rand(2, 1, 7, 8, dtype=torch.float64)
    src = torch.rand(2, 3, 7, 8, dtype=torch.float64)
    expected = torch.stack(
        [torch.stack([naive.guided_filter(guide[b, 0], src[b, c], radius, eps) for c in range(3)]) for b in range(2)]
    )
    torch.testing.assert_close(guided_filter(guide, src, radius, eps), expected)


def test_guided_filter_keeps_constants_and_tends_to_the_box_mean():
    guide, src = torch.rand(1, 1, 12, 14, dtype=torch.float64), torch.rand(1, 2, 12, 14, dtype=torch.float64)
    constant = torch.full_like(src, 0.3)
    torch.testing.assert_close(guided_filter(guide, constant, 3, 1e-4), constant)
    # eps -> inf: a -> 0, b -> mean(p), q -> the box mean of the box mean
    torch.testing.assert_close(guided_filter(guide, src, 2, 1e12), box_filter(box_filter(src, 2), 2))
    # eps -> 0 with the input as its own guide: the filter reproduces the input (a = 1, b = 0)
    torch.testing.assert_close(guided_filter(guide, guide, 2, 1e-12), guide, rtol=0, atol=1e-6)


def test_guided_filter_preserves_an_edge_the_box_filter_blurs():
    guide = torch.zeros(1, 1, 16, 16)
    guide[..., 8:] = 1.0
    noisy = guide + 0.05 * torch.randn(1, 1, 16, 16)
    guided, box = guided_filter(guide, noisy, 3, 1e-3), box_filter(noisy, 3)
    assert (guided - guide).abs().max() < 0.1 < (box - guide).abs().max()


def test_module_matches_the_function_and_bad_input_is_named():
    guide, src = torch.rand(1, 1, 8, 8), torch.rand(1, 4, 8, 8)
    torch.testing.assert_close(GuidedFilter(2, 1e-2)(guide, src), guided_filter(guide, src, 2, 1e-2))
    with pytest.raises(ValueError, match=r"`guide` must have shape \(B, 1, H, W\)"):
        guided_filter(torch.rand(1, 3, 8, 8), src, 2, 1e-2)
    with pytest.raises(ValueError, match="`src` has H=7"):
        guided_filter(guide, torch.rand(1, 4, 7, 8), 2, 1e-2)
    with pytest.raises(ValueError, match="`radius` must be an integer >= 0"):
        GuidedFilter(-1)
    with pytest.raises(ValueError, match="`eps` must be a finite number > 0"):
        guided_filter(guide, src, 2, 0.0)
