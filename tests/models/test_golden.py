"""DDRNet with the official-compatible settings reproduces the official models' golden vectors."""

import pytest
import torch

from mvsblocks.losses import refined_depths
from mvsblocks.models import load_official_checkpoint, official_outputs
from tests.models.reference import golden as load_golden

KEYS = {
    "depth": "depth",
    "photometric_confidence": "photometric_confidence",
    "uncertaintyMap": "uncertainty",
    "depth_values": "hypotheses",
    "prob_volume": "probability",
}


@pytest.fixture(scope="module")
def golden():
    return load_golden()  # vendored under tests/models/reference; a missing file fails


# Probabilities lie in [0, 1] and move by p (1 - p) times a logit change: on the fast kernels (oneDNN,
# folded BatchNorm, streamed volumes) the stage-3 probabilities of these random official weights move
# by about 1.5e-4; the plain kernels by 8e-5 to 1.3e-4, depending on the CPU. Depth, hypotheses and
# uncertainty keep 1e-4.
_FAST_TOLERANCE = {"prob_volume": 5e-4, "photometric_confidence": 5e-4}


@pytest.fixture(
    scope="module", params=[("ddrnet", "plain"), ("casmvsnet", "plain"), ("ddrnet", "fast"), ("casmvsnet", "fast")]
)
def run(request, golden):
    kind, mode = request.param
    model = load_official_checkpoint(golden[kind]["state_dict"]).set_kernels(mode)
    inputs = golden["inputs"]
    with torch.no_grad():
        out = model(inputs["imgs"], inputs["proj_matrices"], inputs["depth_values"])
    return kind, model, out


def _rel(a: torch.Tensor, b: torch.Tensor) -> float:
    return ((a - b).abs().max() / b.abs().max()).item()


def test_auto_detects_kind(run):
    kind, model, _ = run
    assert model.config.sampler == ("learned" if kind == "ddrnet" else "fixed")


# The photometric confidence sums the four probabilities P_{k-1} ... P_{k+2} around k = floor(Σ_j P_j j), so it
# carries four times their error (the plain kernels' stage-3 probabilities move by up to 1.3e-4 on some CPUs,
# against 8e-5 on others: 2e-4 allowed), and it jumps where Σ_j P_j j lies within rounding of an integer, so
# that its floor may flip. There the oracle is either window's sum of the library's own probabilities.
_PLAIN_TOLERANCE = {"prob_volume": 2e-4, "photometric_confidence": 4e-4}
_FLOOR_MARGIN = 1e-4


def _window_sums(probability: torch.Tensor) -> torch.Tensor:
    """``(B, D, H, W)``: entry ``k`` is ``P_{k-1} + ... + P_{k+2}`` (planes outside the volume count 0)."""
    padded = torch.nn.functional.pad(probability, (0, 0, 0, 0, 1, 2))
    return padded.unfold(1, 4, 1).sum(-1)


def _check_confidence(stage: dict, expected: torch.Tensor, tolerance: float) -> None:
    p = stage["probability"]
    index = (p * torch.arange(p.shape[1], dtype=p.dtype).view(1, -1, 1, 1)).sum(1)
    near = (index - index.round()).abs() <= _FLOOR_MARGIN
    confidence = stage["photometric_confidence"]
    scale = expected.abs().max()
    assert ((confidence - expected).abs()[~near].max() / scale).item() < tolerance
    upper = index.round().long().clamp(0, p.shape[1] - 1)[:, None]
    sums = _window_sums(p)
    floor_up = (sums.gather(1, upper)[:, 0] - expected).abs()
    floor_down = (sums.gather(1, (upper - 1).clamp_min(0))[:, 0] - expected).abs()
    either = torch.minimum(floor_up, floor_down)[near]
    assert either.numel() == 0 or (either.max() / scale).item() < tolerance


def test_per_stage_outputs_match(run, golden):
    kind, model, out = run
    for stage, reference in golden[kind]["stages"].items():
        for key, expected in reference.items():
            mine = out[stage][key]
            table = _FAST_TOLERANCE if model.kernels == "fast" else _PLAIN_TOLERANCE
            tolerance = table.get(key, 1e-4)
            assert mine.shape == expected.shape, (stage, key)
            assert torch.equal(out[stage][KEYS[key]], mine), (stage, key)  # the official and the library name
            if key == "photometric_confidence":
                _check_confidence(out[stage], expected, tolerance)
            else:
                assert _rel(mine, expected) < tolerance, (stage, key, _rel(mine, expected))


def test_refined_depth_and_loss_match(run, golden):
    kind, model, out = run
    loss = golden[kind]["loss"]
    # the model's loss: β from its config, (3, 0) for DDR-Net and () for CasMVSNet
    total, last = model.loss()(out, loss["depth_gt_ms"], loss["mask_ms"], dlossw=[0.5, 1.0, 2.0])
    assert total.item() == pytest.approx(loss["total"].item(), rel=1e-5)
    assert last.item() == pytest.approx(loss["last_stage"].item(), rel=1e-5)
    if kind == "ddrnet":
        assert _rel(refined_depths(out)[0], golden["ddrnet"]["refined_depth_stage1"]) < 1e-5
        assert _rel(official_outputs(out)[1][0], golden["ddrnet"]["refined_depth_stage1"]) < 1e-5


def test_last_stage_at_top_level(run):
    _, _, out = run
    assert torch.equal(out["depth"], out["stage3"]["depth"])
    assert "stage1" in out and "depth" in out


def test_official_state_dict_round_trip(run, golden):
    kind, model, _ = run
    official = model.official_state_dict()
    reference = golden[kind]["state_dict"]
    assert set(official) == set(reference)
    assert all(torch.equal(official[k], reference[k]) for k in reference)
