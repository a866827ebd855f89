"""The registry takes any DepthRangeSampler; a custom sampler is written from the public helpers."""

import pytest
import torch

from mvsblocks.models import DDRNet, DDRNetConfig
from mvsblocks.ranges import (
    DepthRangeSampler,
    FixedRange,
    PreviousStage,
    RangeSample,
    SceneRange,
    check_previous_stage,
    make_sampler,
    register_sampler,
    sampler_names,
    stage_interval,
    uniform_hypotheses,
    upsample_map,
)
from mvsblocks.ranges.registry import _REGISTRY
from tests.models._toy import toy_inputs


class BandAroundDepth(DepthRangeSampler):
    """Not a RelativeRange: ``d ± width · r · Δ0``, with its own ``width`` option and no ``clamp``."""

    def __init__(self, num_hypotheses: int, interval_ratio: float, *, width: float = 4.0) -> None:
        super().__init__(num_hypotheses)
        self.interval_ratio, self.width = interval_ratio, width

    def bounds(self, prev, scene):
        return self._at(prev, scene, tuple(prev.depth.shape[-2:]))

    def forward(self, prev, scene, size):
        lo, hi = self._at(prev, scene, size)
        return RangeSample(uniform_hypotheses(lo, hi, self.num_hypotheses), lo, hi)

    def _at(self, prev, scene, size):
        check_previous_stage(prev, scene)
        depth = upsample_map(prev.depth, size)
        half = stage_interval(self.interval_ratio, scene, depth, self.width)
        return depth - half, depth + half


@pytest.fixture
def band():
    register_sampler("band", BandAroundDepth)
    yield BandAroundDepth
    del _REGISTRY["band"]


def test_any_sampler_subclass_registers_and_takes_its_options_from_the_config(band):
    assert "band" in sampler_names()
    sampler = make_sampler("band", 8, 2.0, clamp=False, width=1.5)  # clamp: not taken, so not passed
    assert isinstance(sampler, band) and sampler.width == 1.5
    config = DDRNetConfig(sampler="band", num_hypotheses=(16, 8, 8), sampler_options={"width": 2.0})
    assert config.refined_loss_weights == ()  # the preset of a sampler that reads no uncertainty
    model = DDRNet(config).eval()
    imgs, cams, dv = toy_inputs(H=32, W=32)
    with torch.no_grad():
        out = model(imgs, cams, dv)
    # oracle: stage 2 samples d1 ± 2 · r_2 · Δ0 around the upsampled stage-1 depth
    scene = SceneRange.from_depth_values(dv)
    half = 2.0 * 2.0 * float(scene.interval[0])
    lo = upsample_map(out.stages[0].depth, (16, 16)) - half
    torch.testing.assert_close(out.stages[1].hypotheses[:, 0], lo, rtol=1e-5, atol=1e-3)
    torch.testing.assert_close(out.stages[1].range_lo, out.stages[0].depth - half, rtol=1e-5, atol=1e-3)
    with pytest.raises(ValueError, match=r"`sampler_options` has 'scale', which is no option of sampler='band'"):
        DDRNetConfig(sampler="band", sampler_options={"scale": 1.0})


def test_make_sampler_names_an_unknown_option():
    with pytest.raises(
        ValueError, match=r"sampler 'fixed' \(FixedRange\) takes no option 'lam'; its options are \['scale'\]"
    ):
        make_sampler("fixed", 8, 1.0, lam=2.0)


def test_an_option_that_does_not_apply_is_refused():
    from mvsblocks.ranges import LearnedRange

    assert LearnedRange(8, 2.0, lam=3.0).lam == 3.0
    with pytest.raises(ValueError, match="`scale` does not apply with `lam`"):
        LearnedRange(8, 2.0, lam=3.0, scale=2.0)
    with pytest.raises(ValueError, match="`scale` does not apply with `lam`"):
        DDRNet(DDRNetConfig(range_lambda=3.0, range_scale=2.0))


def test_register_refuses_what_is_no_sampler():
    with pytest.raises(TypeError, match="concrete DepthRangeSampler subclass"):
        register_sampler("no", torch.nn.Identity)
    with pytest.raises(TypeError, match="concrete DepthRangeSampler subclass"):
        register_sampler("abstract", DepthRangeSampler)
    with pytest.raises(TypeError, match="`name` must be a string"):
        register_sampler(3, FixedRange)


def test_upsample_map_is_bilinear_half_pixel_and_checks_its_inputs():
    x = torch.rand(2, 3, 4, dtype=torch.float64)
    up = upsample_map(x, (6, 8))
    naive = torch.nn.functional.interpolate(x[:, None], size=(6, 8), mode="bilinear", align_corners=False)[:, 0]
    assert torch.equal(up, naive) and upsample_map(x, (3, 4)) is x
    # half-pixel centres: output pixel i samples the ramp at i / 2 - 1/4 (clamped at the borders)
    ramp = torch.arange(4.0).view(1, 1, 4).expand(1, 2, 4)
    assert torch.allclose(upsample_map(ramp, (2, 8))[0, 0], (torch.arange(8) / 2 - 0.25).clamp(0, 3))
    with pytest.raises(ValueError, match=r"`x` must have shape \(B, h, w\)"):
        upsample_map(torch.rand(1, 1, 3, 4), (6, 8))
    with pytest.raises(ValueError, match="`size` must be"):
        upsample_map(x, (6,))


def test_previous_stage_checks_are_public():
    scene = SceneRange.from_depth_values(torch.linspace(1.0, 2.0, 8)[None])
    with pytest.raises(ValueError, match="prev.uncertainty"):
        check_previous_stage(PreviousStage(torch.ones(1, 4, 5), None, None, torch.ones(1, 8, 10)), scene)
