"""DDRNet with the official-compatible settings reproduces the official models' golden vectors."""

import pytest
import torch

from mvsblocks.losses import cas_mvsnet_loss
from mvsblocks.models import load_official_checkpoint
from tests.data.reference import golden as load_golden

KEYS = {
    "depth": "depth",
    "photometric_confidence": "photometric_confidence",
    "uncertaintyMap": "uncertainty",
    "depth_values": "hypotheses",
    "prob_volume": "probability",
}


@pytest.fixture(scope="module")
def golden():
    return load_golden()  # vendored under tests/data/reference; a missing file fails


# Probabilities lie in [0, 1] and move by p (1 - p) times a logit change: on the fast kernels (oneDNN,
# folded BatchNorm, streamed volumes) the stage-3 probabilities of these random official weights move
# by about 1.5e-4; the plain kernels stay at 8e-5. Depth, hypotheses and uncertainty keep 1e-4.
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


def test_per_stage_outputs_match(run, golden):
    kind, model, out = run
    for stage, reference in golden[kind]["stages"].items():
        for key, expected in reference.items():
            mine = out[stage][key]
            tolerance = _FAST_TOLERANCE.get(key, 1e-4) if model.kernels == "fast" else 1e-4
            assert mine.shape == expected.shape, (stage, key)
            assert _rel(mine, expected) < tolerance, (stage, key, _rel(mine, expected))
            assert _rel(out[stage][KEYS[key]], expected) < tolerance


def test_refined_depth_and_loss_match(run, golden):
    kind, _, out = run
    loss = golden[kind]["loss"]
    total, last = cas_mvsnet_loss(out, loss["depth_gt_ms"], loss["mask_ms"], dlossw=[0.5, 1.0, 2.0])
    assert total.item() == pytest.approx(loss["total"].item(), rel=1e-5)
    assert last.item() == pytest.approx(loss["last_stage"].item(), rel=1e-5)
    if kind == "ddrnet":
        assert _rel(out["stage1"]["refined_depth"], golden["ddrnet"]["refined_depth_stage1"]) < 1e-5
        assert _rel(out.refine_depth_map[0], golden["ddrnet"]["refined_depth_stage1"]) < 1e-5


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
