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


@pytest.fixture(scope="module", params=["ddrnet", "casmvsnet"])
def run(request, golden):
    kind = request.param
    model = load_official_checkpoint(golden[kind]["state_dict"])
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
    kind, _, out = run
    for stage, reference in golden[kind]["stages"].items():
        for key, expected in reference.items():
            mine = out[stage][key]
            assert mine.shape == expected.shape, (stage, key)
            assert _rel(mine, expected) < 1e-4, (stage, key, _rel(mine, expected))
            assert _rel(out[stage][KEYS[key]], expected) < 1e-4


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
