"""RealismMix and the ``realistic-hard`` and ``realistic-hard-wide`` presets: per-scene draws of one of several Realism.

Oracles: the binomial spread of the draw shares around the weights, bitwise equality with the sample of
the same seed made from the drawn part (so every exact-depth test of a Realism carries over), the spans of
``realistic-broad`` (the hard parts stay inside them, but for the far part's arcs, which reach 2°) and the
panel's held-out orbit rig.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from mvsblocks.synthetic import (
    CONDITIONS,
    SCENE_PRESETS,
    Realism,
    RealismMix,
    RealisticMVSDataset,
    item_seed,
    make_realistic_sample,
)

pytestmark = pytest.mark.usefixtures("one_thread")

SMALL = {"num_views": 2, "height": 32, "width": 64, "num_depth": 8}
SPANS = ("baseline", "angle", "far_background", "specular_strength", "fov", "distance")


def test_draw_shares_follow_the_weights():
    parts = (Realism(), Realism(specular=1.0), Realism(noisy=1.0))
    mix = RealismMix(parts, (1.0, 2.0, 5.0))
    n = 8000
    drawn = [mix.pick(seed) for seed in range(n)]
    for part, weight in zip(parts, (1 / 8, 2 / 8, 5 / 8)):
        count = sum(d is part for d in drawn)
        sigma = math.sqrt(n * weight * (1 - weight))
        assert abs(count - n * weight) < 5 * sigma, (part, count)


def test_draws_are_deterministic_and_a_plain_realism_picks_itself():
    mix = SCENE_PRESETS["realistic-hard"]
    assert [mix.pick(s) for s in range(50)] == [mix.pick(s) for s in range(50)]
    assert len({mix.parts.index(mix.pick(s)) for s in range(200)}) == len(mix.parts)
    realism = Realism(thin=0.5)
    assert all(realism.pick(s) is realism for s in range(5))


@pytest.mark.parametrize("seed", [0, 3, 11])
def test_a_mix_sample_is_the_sample_of_its_drawn_part(seed):
    mix = RealismMix((Realism(rigs=("stereo",)), Realism(rigs=("arc",), specular=1.0)), (1.0, 1.0))
    a = make_realistic_sample(seed, realism=mix, **SMALL)
    b = make_realistic_sample(seed, realism=mix.pick(seed), **SMALL)
    assert torch.equal(a.images, b.images) and torch.equal(a.extrinsics, b.extrinsics)
    assert all(torch.equal(a.depth_ms[k], b.depth_ms[k]) for k in a.depth_ms)
    assert torch.equal(a.depth_values, b.depth_values)


def test_the_dataset_draws_each_items_part_from_its_seed():
    mix = RealismMix((Realism(rigs=("stereo",)), Realism(rigs=("forward",))), (1.0, 1.0))
    ds = RealisticMVSDataset(4, seed=5, realism=mix, **SMALL)
    for index in range(4):
        expected = make_realistic_sample(item_seed(5, index), realism=mix.pick(item_seed(5, index)), **SMALL)
        assert torch.equal(ds[index]["imgs"], expected.images)
        assert torch.equal(ds[index]["depth"]["stage3"], expected.depth_ms["stage3"])


@pytest.mark.parametrize(
    ("parts", "weights", "message"),
    [
        ((), (), r"`parts` must be a non-empty tuple of Realism"),
        (("realistic",), (1.0,), r"`parts` must be a non-empty tuple of Realism"),
        ((Realism(),), (1.0, 2.0), r"`weights` must hold one weight per part \(1\), got 2"),
        ((Realism(), Realism()), (1.0, 0.0), r"`weights` must be finite and positive"),
        ((Realism(),), (float("nan"),), r"`weights` must be finite and positive"),
    ],
)
def test_bad_mixes_are_refused(parts, weights, message):
    with pytest.raises(ValueError, match=message):
        RealismMix(parts, weights)


def test_the_hard_preset_draws_the_ends_of_the_broad_spans():
    broad, hard = SCENE_PRESETS["realistic-broad"], SCENE_PRESETS["realistic-hard"]
    assert isinstance(hard, RealismMix) and hard.parts[0] == broad and hard.weights[0] == max(hard.weights)
    assert "orbit" not in hard.rigs  # the panel's held-out rig
    wide, far, glossy = hard.parts[1:]
    for part in hard.parts:
        assert set(part.rigs) <= set(broad.rigs)
        for span in SPANS:
            (lo, hi), (broad_lo, broad_hi) = getattr(part, span), getattr(broad, span)
            broad_lo = 2.0 if (part, span) == (far, "angle") else broad_lo  # the far part's arcs reach 2°
            assert broad_lo <= lo <= hi <= broad_hi, (part, span)
        same = ("baseline", "angle", "far_background", "specular", "specular_strength", "rigs")
        assert dataclasses.replace(part, **{name: getattr(broad, name) for name in same}) == broad
    assert wide.angle[0] > broad.angle[0] and wide.baseline[0] > broad.baseline[0]
    assert far.far_background[0] > broad.far_background[0] and far.baseline[1] < broad.baseline[1]
    assert far.angle[0] < broad.angle[0] and far.angle[1] < broad.angle[1]
    assert glossy.specular == 1.0 and glossy.specular_strength[0] > broad.specular_strength[0]
    for name, part in (("wide_baseline", wide), ("far_range", far), ("specular", glossy)):
        assert part != CONDITIONS[name]  # training rigs and the broad knobs, not the panel's conditions


def test_the_hard_wide_preset_draws_the_hard_parts_with_twice_the_wide_share():
    hard, hard_wide = SCENE_PRESETS["realistic-hard"], SCENE_PRESETS["realistic-hard-wide"]
    assert isinstance(hard_wide, RealismMix) and hard_wide.parts == hard.parts
    assert "orbit" not in hard_wide.rigs  # the panel's held-out rig
    n = 4000
    wide = sum(hard_wide.pick(seed) is hard.parts[1] for seed in range(n))
    share = hard.weights[1] / sum(hard.weights) * 2
    assert abs(wide - n * share) < 5 * math.sqrt(n * share * (1 - share)), wide
