import pytest
import torch

from mvsblocks import SoftArgmin, photometric_confidence, soft_argmin
from mvsblocks.regression import depth_regression


def _naive_confidence(p: torch.Tensor) -> torch.Tensor:
    B, D, H, W = p.shape
    out = torch.zeros(B, H, W, dtype=p.dtype)
    for b in range(B):
        for y in range(H):
            for x in range(W):
                j = int(sum(p[b, i, y, x].item() * i for i in range(D)))
                j = min(max(j, 0), D - 1)
                out[b, y, x] = sum(p[b, i, y, x] for i in range(j - 1, j + 3) if 0 <= i < D)
    return out


def test_one_hot_gives_its_hypothesis_exactly():
    hyp = torch.tensor([[425.0, 430.3, 501.7, 777.0]])
    for j in range(4):
        p = torch.zeros(1, 4, 3, 2)
        p[:, j] = 1.0
        assert torch.equal(soft_argmin(p, hyp), torch.full((1, 3, 2), hyp[0, j].item()))


def test_per_pixel_hypotheses_expectation():
    p = torch.softmax(torch.randn(2, 5, 3, 4, dtype=torch.float64), 1)
    hyp = torch.rand(2, 5, 3, 4, dtype=torch.float64) * 10
    expected = torch.einsum("bdhw,bdhw->bhw", p, hyp)
    assert torch.allclose(soft_argmin(p, hyp), expected)


def test_confidence_matches_naive_definition():
    p = torch.softmax(3 * torch.randn(2, 7, 3, 4, dtype=torch.float64), 1)
    assert torch.allclose(photometric_confidence(p), _naive_confidence(p))


def test_confidence_at_the_borders():
    p = torch.zeros(1, 6, 1, 2)
    p[0, 0, 0, 0] = 1.0  # j = 0: mass of P_0 .. P_2 (P_-1 is outside)
    p[0, 5, 0, 1] = 1.0  # j = 5: mass of P_4, P_5
    assert torch.equal(photometric_confidence(p), torch.ones(1, 1, 2))


def test_from_cost_softmaxes_over_depth():
    cost = torch.randn(1, 8, 2, 3)
    hyp = torch.linspace(1, 2, 8).expand(1, 8)
    out = depth_regression(cost, hyp)
    assert torch.allclose(out.probability.sum(1), torch.ones(1, 2, 3))
    assert torch.allclose(depth_regression(-cost, hyp, "cost").depth, out.depth)
    module = SoftArgmin()(cost, hyp)
    assert torch.equal(module.depth, out.depth)


def test_the_three_inputs_agree_with_a_naive_softmax_and_expectation():
    logits = torch.randn(2, 6, 3, 4, dtype=torch.float64)
    hyp = torch.rand(2, 6, 3, 4, dtype=torch.float64) + 1.0
    p = torch.exp(logits) / torch.exp(logits).sum(1, keepdim=True)
    expected = (p * hyp).sum(1)
    for name, volume in (("logits", logits), ("cost", -logits), ("probability", p)):
        out = SoftArgmin(input=name)(volume, hyp)
        assert torch.allclose(out.depth, expected), name
        assert torch.allclose(out.confidence, _naive_confidence(p)), name
    with pytest.raises(ValueError, match="`input` must be one of"):
        SoftArgmin(input="energy")


def test_half_precision_logits_give_a_float32_probability():
    logits = torch.randn(1, 8, 2, 3).half()
    out = depth_regression(logits, torch.linspace(1, 2, 8).expand(1, 8))
    assert out.probability.dtype == torch.float32 and out.depth.dtype == torch.float32


def test_one_keyword_input():
    """``input=`` is the one way to say what the volume holds; the old flags and bool forms are refused."""
    cost = torch.randn(1, 8, 2, 3)
    hyp = torch.linspace(1, 2, 8).expand(1, 8)
    assert torch.equal(SoftArgmin(input="cost")(cost, hyp).depth, SoftArgmin("logits")(-cost, hyp).depth)
    for kwargs in ({"from_logits": True}, {"logits": False}):
        with pytest.raises(TypeError, match="unexpected keyword argument"):
            SoftArgmin(**kwargs)
    with pytest.raises(TypeError, match="`input` must be one of"):
        SoftArgmin(True)
    import mvsblocks.regression as regression

    assert not hasattr(regression, "soft_argmin_from_cost")


def test_gradcheck():
    p = torch.softmax(torch.randn(1, 4, 2, 3, dtype=torch.float64), 1).requires_grad_()
    hyp = torch.rand(1, 4, 2, 3, dtype=torch.float64).requires_grad_()
    assert torch.autograd.gradcheck(soft_argmin, (p, hyp))
    cost = torch.randn(1, 4, 2, 3, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda c: SoftArgmin()(c, hyp.detach()).depth, (cost,))


def test_errors():
    with pytest.raises(ValueError, match=r"`probability` must have shape \(B, D, H, W\)"):
        soft_argmin(torch.rand(4, 3, 2), torch.rand(1, 4))
    with pytest.raises(ValueError, match="`hypotheses` has D=3 at dim 1 but `probability` has D=4"):
        soft_argmin(torch.rand(1, 4, 3, 2), torch.rand(1, 3))
    with pytest.raises(ValueError, match="must share"):
        soft_argmin(torch.rand(1, 4, 3, 2), torch.rand(1, 4, 2, 2))


def _naive_expectation(scores: torch.Tensor, hyp: torch.Tensor) -> torch.Tensor:
    """Σ_j exp(s_j) L_j / Σ_j exp(s_j), pixel by pixel, with the maximum subtracted."""
    B, D, H, W = scores.shape
    out = torch.zeros(B, H, W, dtype=torch.float64)
    for b in range(B):
        for y in range(H):
            for x in range(W):
                s = [float(scores[b, j, y, x]) for j in range(D)]
                weights = [torch.exp(torch.tensor(v - max(s), dtype=torch.float64)) for v in s]
                out[b, y, x] = sum(w * float(hyp[b, j]) for j, w in enumerate(weights)) / sum(weights)
    return out


@pytest.mark.parametrize("temperature", [0.05, 0.5, 3.0])
def test_temperature_divides_the_scores_before_the_softmax(temperature):
    cost = torch.rand(2, 6, 3, 2, dtype=torch.float64) * 40  # e.g. SAD in grey levels
    hyp = torch.linspace(500.0, 800.0, 6, dtype=torch.float64).expand(2, 6)
    expected = _naive_expectation(-cost / temperature, hyp)
    for out in (
        depth_regression(cost, hyp, "cost", temperature=temperature),
        SoftArgmin("cost", temperature=temperature)(cost, hyp),
        depth_regression(-cost, hyp, "logits", temperature=temperature),
    ):
        torch.testing.assert_close(out.depth, expected, rtol=1e-12, atol=1e-9)
        torch.testing.assert_close(out.probability.sum(1), torch.ones(2, 3, 2, dtype=torch.float64))


def test_temperature_limits_and_the_default():
    cost = torch.rand(1, 5, 4, 4, dtype=torch.float64)
    hyp = torch.arange(1.0, 6.0, dtype=torch.float64)[None]
    cold = depth_regression(cost, hyp, "cost", temperature=1e-6).depth
    torch.testing.assert_close(cold, hyp[0][cost.argmin(1)], rtol=0, atol=1e-9)  # the arg-min
    hot = depth_regression(cost, hyp, "cost", temperature=1e6).depth
    torch.testing.assert_close(hot, torch.full_like(hot, 3.0), rtol=0, atol=1e-5)  # the hypotheses' mean
    assert torch.equal(
        depth_regression(cost, hyp, "cost", temperature=1.0).depth, depth_regression(cost, hyp, "cost").depth
    )
    assert "temperature=0.5" in repr(SoftArgmin("cost", temperature=0.5)) and "temperature" not in repr(SoftArgmin())


@pytest.mark.parametrize("temperature", [0, -1.0, float("nan"), float("inf"), True, "1"])
def test_bad_temperatures_are_refused(temperature):
    volume, hyp = torch.rand(1, 4, 2, 2), torch.rand(1, 4)
    with pytest.raises(ValueError, match="`temperature` must be a finite number > 0"):
        depth_regression(volume, hyp, "cost", temperature=temperature)
    with pytest.raises(ValueError, match="`temperature` must be a finite number > 0"):
        SoftArgmin(temperature=temperature)


def test_probability_input_takes_no_temperature():
    p = torch.softmax(torch.rand(1, 4, 2, 2), 1)
    with pytest.raises(ValueError, match='`temperature` must be 1 with input="probability"'):
        depth_regression(p, torch.rand(1, 4), "probability", temperature=2.0)
    with pytest.raises(ValueError, match='`temperature` must be 1 with input="probability"'):
        SoftArgmin("probability", temperature=0.5)
    assert torch.equal(SoftArgmin("probability", temperature=1.0)(p, torch.ones(1, 4)).probability, p)
