"""ZNCC and census against naive float64 window loops; their invariances; texture-less windows; bad input."""

import pytest
import torch

from mvsblocks.baselines import census_distance, census_transform, zncc
from tests.baselines import naive


@pytest.mark.parametrize("window", [3, 5])
@pytest.mark.parametrize("masked", [False, True])
def test_zncc_equals_the_naive_window_loop(window, masked):
    reference = torch.rand(2, 3, 7, 9, dtype=torch.float64)
    source = 0.6 * reference + 0.4 * torch.rand_like(reference)
    mask = torch.rand(2, 7, 9) > 0.3 if masked else None
    expected = torch.stack([naive.zncc(reference[b], source[b], window, None if mask is None else mask[b])
                            for b in range(2)])  # fmt: skip
    torch.testing.assert_close(zncc(reference, source, window, mask), expected, rtol=0, atol=1e-10)


def test_zncc_float32_is_close_to_float64():
    reference, source = torch.rand(1, 1, 12, 12, dtype=torch.float64), torch.rand(1, 1, 12, 12, dtype=torch.float64)
    expected = zncc(reference, source, 5)
    torch.testing.assert_close(zncc(reference.float(), source.float(), 5).double(), expected, rtol=0, atol=1e-4)


def test_zncc_is_invariant_to_gain_and_offset_and_neutral_on_flat_windows():
    reference = torch.rand(1, 1, 16, 16)
    torch.testing.assert_close(zncc(reference, 0.3 * reference + 5.0), torch.ones(1, 16, 16), rtol=0, atol=1e-4)
    torch.testing.assert_close(zncc(reference, -reference), -torch.ones(1, 16, 16), rtol=0, atol=1e-4)
    flat = torch.full_like(reference, 0.7)
    for score in (zncc(reference, flat), zncc(flat, reference), zncc(flat, flat)):
        assert torch.isfinite(score).all() and score.abs().max() == 0


def test_zncc_mask_leaves_invalid_samples_out():
    reference = torch.rand(1, 1, 10, 10, dtype=torch.float64)
    source = reference.clone()
    mask = torch.ones(1, 10, 10, dtype=torch.bool)
    mask[:, :, :3] = False
    source[..., :3] = torch.rand(1, 1, 10, 3, dtype=torch.float64)  # garbage where the mask is False
    score = zncc(reference, source, 5, mask)
    torch.testing.assert_close(score[:, :, 3:], torch.ones(1, 10, 7, dtype=torch.float64))


def test_census_transform_bits_are_neighbour_less_than_centre():
    image = torch.rand(1, 3, 6, 7, dtype=torch.float64)
    bits = census_transform(image, 5)
    grey = image.mean(1)[0]
    radius = 2
    for y, x in [(0, 0), (2, 3), (5, 6), (3, 1)]:
        offsets = [(dy, dx) for dy in range(-radius, radius + 1) for dx in range(-radius, radius + 1) if dy or dx]
        expected = naive.census_bits(grey, y, x, radius)
        got = {o: bool(bits[0, k, y, x]) for k, o in enumerate(offsets) if o in expected}
        assert got == expected
        outside = [k for k, o in enumerate(offsets) if o not in expected]
        assert not bits[0, outside, y, x].any()


@pytest.mark.parametrize("window", [3, 5])
@pytest.mark.parametrize("masked", [False, True])
def test_census_distance_equals_the_naive_window_loop(window, masked):
    reference = torch.rand(2, 1, 8, 9, dtype=torch.float64)
    source = reference + 0.3 * torch.randn_like(reference)
    mask = torch.rand(2, 8, 9) > 0.3 if masked else None
    expected = torch.stack([naive.census_distance(reference[b], source[b], window, None if mask is None else mask[b])
                            for b in range(2)])  # fmt: skip
    torch.testing.assert_close(census_distance(reference, source, window, mask), expected, rtol=0, atol=1e-12)


def test_census_is_invariant_to_increasing_maps_and_finite_on_flat_images():
    reference = torch.rand(1, 3, 12, 12)
    assert census_distance(reference, 2.0 * reference - 0.4, 7).max() == 0
    flat = torch.full_like(reference, 0.5)
    assert census_distance(flat, flat).max() == 0 and torch.isfinite(census_distance(reference, flat)).all()


def test_bad_input_names_the_argument():
    x = torch.rand(1, 1, 8, 8)
    with pytest.raises(ValueError, match="`window` must be odd"):
        zncc(x, x, 4)
    with pytest.raises(ValueError, match=r"`window` must be an integer >= 3"):
        census_distance(x, x, 1)
    with pytest.raises(ValueError, match=r"`source` \(B, C, H, W\)=\(1, 1, 8, 9\) must match"):
        zncc(x, torch.rand(1, 1, 8, 9))
    with pytest.raises(ValueError, match=r"`reference` must have shape \(B, C, H, W\)"):
        zncc(x[0], x[0])
    with pytest.raises(ValueError, match="`mask` must be a bool"):
        zncc(x, x, mask=torch.ones(1, 8, 8))
    with pytest.raises(ValueError, match="`source` must be finite"):
        census_distance(x, torch.full_like(x, float("nan")))
