import pytest
import torch
import torch.nn.functional as F

from mvsblocks.ranges import (
    FixedRange,
    FullRange,
    LearnedRange,
    PreviousStage,
    SceneRange,
    VarianceRange,
    uniform_hypotheses,
)

DTU = torch.tensor([425.0 + 2.65 * i for i in range(192)])


def _scene(B=1):
    values = torch.stack([DTU + 100.0 * b for b in range(B)])
    return SceneRange.from_depth_values(values)


def _prev(B=1, h=4, w=5, depth=600.0, uncertainty=None):
    d = torch.full((B, h, w), depth) + torch.rand(B, h, w)
    return PreviousStage(d, None, None, uncertainty)


def test_scene_range_per_item_and_official():
    values = torch.stack([DTU, 2 * DTU])
    scene = SceneRange.from_depth_values(values)
    assert torch.allclose(scene.interval, (values[:, -1] - values[:, 0]).double() / 192)
    official = SceneRange.from_depth_values(values, first_item_only=True)
    assert torch.equal(official.depth_max, values[:1, -1].expand(2))
    assert torch.equal(official.sweep_max, values[:, -1])  # the first sweep stays per item


@pytest.mark.parametrize(
    "sampler",
    [FixedRange(32, 2.0, clamp=False), LearnedRange(32, 2.0, clamp=False), VarianceRange(32, 2.0, clamp=False)],
)
def test_hypotheses_uniform_inside_range_and_counted(sampler):
    B, h, w = 2, 4, 5
    prob = torch.softmax(torch.randn(B, 48, h, w), 1)
    hyp = torch.linspace(425, 935, 48).view(1, 48, 1, 1).expand(B, 48, h, w)
    prev = PreviousStage((prob * hyp).sum(1), prob, hyp, 0.5 + 0.5 * torch.rand(B, h, w))
    out = sampler(prev, _scene(B), (8, 10))
    assert out.hypotheses.shape == (B, 32, 8, 10)
    assert torch.allclose(out.hypotheses[:, 0], out.lo) and torch.allclose(out.hypotheses[:, -1], out.hi, atol=1e-3)
    steps = out.hypotheses.diff(dim=1)
    assert torch.allclose(steps, steps[:, :1].expand_as(steps), atol=1e-3)
    assert (steps > 0).all()


def test_fixed_half_width_is_casmvsnet():
    scene = _scene()
    prev = _prev()
    lo, hi = FixedRange(32, 2.0, clamp=False).bounds(prev, scene)
    half = 32 / 2 * 2.0 * (DTU[-1] - DTU[0]) / 192
    assert torch.allclose(prev.depth - lo, half.expand_as(lo), atol=1e-4)
    assert torch.allclose(hi - prev.depth, half.expand_as(hi), atol=1e-4)


def test_learned_with_unit_uncertainty_is_1_5_times_fixed():
    scene = _scene(2)
    prev = _prev(2, uncertainty=torch.ones(2, 4, 5))
    lo_f, hi_f = FixedRange(8, 1.0, clamp=False).bounds(prev, scene)
    lo_l, hi_l = LearnedRange(8, 1.0, clamp=False).bounds(prev, scene)
    assert torch.allclose(hi_l - lo_l, 1.5 * (hi_f - lo_f), atol=1e-4)


def test_learned_absolute_lambda():
    prev = _prev(uncertainty=torch.full((1, 4, 5), 0.5))
    _, hi = LearnedRange(8, 1.0, clamp=False, lam=10.0).bounds(prev, _scene())
    assert torch.allclose(hi - prev.depth, torch.full_like(hi, 5.0), atol=1e-4)


def test_variance_width_matches_known_gaussian_sigma():
    sigma, mu = 12.0, 650.0
    L = torch.linspace(425, 935, 192, dtype=torch.float64).view(1, 192, 1, 1)
    p = torch.exp(-0.5 * ((L - mu) / sigma) ** 2)
    p = p / p.sum(1, keepdim=True)
    prev = PreviousStage((p * L).sum(1), p, L)
    scene = SceneRange.from_depth_values(DTU.double()[None])
    lo, hi = VarianceRange(32, 2.0, clamp=False, lam=1.5).bounds(prev, scene)
    assert float(hi - prev.depth) == pytest.approx(1.5 * sigma, rel=1e-3)
    assert float(prev.depth - lo) == pytest.approx(1.5 * sigma, rel=1e-3)


def test_variance_never_collapses_and_respects_zero():
    L = torch.linspace(1.0, 10.0, 8).view(1, 8, 1, 1)
    one_hot = torch.zeros(1, 8, 1, 1)
    one_hot[:, 0] = 1.0
    prev = PreviousStage((one_hot * L).sum(1), one_hot, L)
    scene = SceneRange.from_depth_values(torch.linspace(1.0, 10.0, 16)[None])
    lo, hi = VarianceRange(8, 1.0, clamp=False, min_half_width=1.0).bounds(prev, scene)
    assert float(hi - lo) > 0
    assert float(lo) >= 0.0


def test_clamp_keeps_ranges_inside_scene_per_item():
    scene = _scene(2)  # item 1 covers [525, 1032]
    d = torch.stack([torch.full((4, 5), 430.0), torch.full((4, 5), 1030.0)])
    prev = PreviousStage(d, None, None, torch.ones(2, 4, 5))
    out = LearnedRange(32, 2.0, clamp=True)(prev, scene, (8, 10))
    assert torch.allclose(out.lo[0], torch.full((8, 10), float(DTU[0])))
    assert torch.allclose(out.hi[1], torch.full((8, 10), float(DTU[-1] + 100)))
    unclamped = LearnedRange(32, 2.0, clamp=False)(prev, scene, (8, 10))
    assert (unclamped.lo[0] < DTU[0]).all()


def test_upsampling_is_bilinear_half_pixel():
    prev = PreviousStage(600.0 + 10 * torch.rand(1, 4, 5), None, None)
    out = FixedRange(8, 1.0, clamp=False)(prev, _scene(), (8, 10))
    centre = (out.lo + out.hi) / 2
    expected = F.interpolate(prev.depth[:, None], (8, 10), mode="bilinear", align_corners=False)[:, 0]
    assert torch.allclose(centre, expected, atol=1e-3)


def test_full_range_and_inverse_depth():
    scene = _scene(2)
    out = FullRange(48)(None, scene, (3, 4))
    assert out.hypotheses.shape == (2, 48, 3, 4)
    assert torch.allclose(out.hypotheses[1, :, 0, 0], torch.linspace(525.0, float(DTU[-1] + 100), 48), atol=1e-3)
    inv = FullRange(48, inverse_depth=True)(None, scene, (3, 4)).hypotheses[0, :, 0, 0]
    steps = (1.0 / inv).diff()
    assert torch.allclose(steps, steps[:1].expand_as(steps), rtol=1e-3)
    assert inv[0] == pytest.approx(float(DTU[0])) and inv[-1] == pytest.approx(float(DTU[-1]), rel=1e-5)


def test_uniform_hypotheses_example():
    assert torch.allclose(
        uniform_hypotheses(torch.tensor([2.0]), torch.tensor([4.0]), 3), torch.tensor([[2.0, 3.0, 4.0]])
    )


def test_errors():
    with pytest.raises(ValueError, match="needs the previous stage"):
        FixedRange(8, 1.0)(None, _scene(), (4, 4))
    with pytest.raises(ValueError, match="REM uncertainty"):
        LearnedRange(8, 1.0, clamp=False).bounds(_prev(), _scene())
    with pytest.raises(ValueError, match="strictly increasing"):
        SceneRange.from_depth_values(torch.tensor([[3.0, 2.0, 1.0]]))
    with pytest.raises(ValueError, match=r"`depth_values` must have shape \(B, D\)"):
        SceneRange.from_depth_values(torch.tensor([1.0, 2.0]))


def test_gradcheck_learned_hypotheses_wrt_uncertainty():
    scene = SceneRange.from_depth_values(DTU.double()[None])
    depth = torch.full((1, 3, 4), 650.0, dtype=torch.float64)
    c = (0.5 + 0.4 * torch.rand(1, 3, 4, dtype=torch.float64)).requires_grad_()

    def hypotheses(u):
        return LearnedRange(8, 1.0, clamp=True)(PreviousStage(depth, None, None, u), scene, (6, 8)).hypotheses

    assert torch.autograd.gradcheck(hypotheses, (c,))


def test_full_range_bounds_are_the_scene_sweep_at_the_previous_size():
    scene = _scene(2)
    lo, hi = FullRange(8).bounds(_prev(2, h=3, w=4), scene)
    assert lo.shape == hi.shape == (2, 3, 4)
    assert torch.equal(lo[1], torch.full((3, 4), float(scene.sweep_min[1])))
    assert torch.equal(hi[0], torch.full((3, 4), float(scene.sweep_max[0])))


def test_registry_builds_every_sampler_by_name_and_names_the_choices():
    from mvsblocks.ranges import SAMPLERS, make_sampler, register_sampler, sampler_names

    assert sampler_names() == tuple(SAMPLERS) == ("learned", "fixed", "variance")
    for name, cls in SAMPLERS.items():
        sampler = make_sampler(name, 16, 2.0, clamp=False)
        assert type(sampler) is cls
        assert (sampler.num_hypotheses, sampler.interval_ratio, sampler.clamp) == (16, 2.0, False)
    assert make_sampler("fixed", 8, 1.0, scale=2.0).scale == 2.0
    with pytest.raises(ValueError, match=r"`sampler` must be one of \('learned', 'fixed', 'variance'\)"):
        make_sampler("magic", 8, 1.0)
    with pytest.raises(TypeError, match="DepthRangeSampler subclass"):
        register_sampler("not-a-sampler", dict)
    with pytest.raises(ValueError, match="already registered"):
        register_sampler("fixed", LearnedRange)


def test_a_registered_sampler_is_usable_by_the_config_and_the_model():
    from mvsblocks.models import DDRNet, DDRNetConfig
    from mvsblocks.ranges import register_sampler
    from mvsblocks.ranges.registry import _REGISTRY

    class HalfFixed(FixedRange):
        def half_widths(self, prev, scene, size):
            below, above = super().half_widths(prev, scene, size)
            return below / 2, above / 2

    register_sampler("half_fixed", HalfFixed)
    try:
        model = DDRNet(DDRNetConfig(sampler="half_fixed", num_hypotheses=(16, 8, 8), refined_loss_weights=()))
        assert isinstance(model.stages[1].sampler, HalfFixed) and model.stages[0].rem is None
    finally:
        del _REGISTRY["half_fixed"]
    with pytest.raises(ValueError, match="sampler"):
        DDRNetConfig(sampler="half_fixed")
