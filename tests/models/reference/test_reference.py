"""The vendored reference data loads, is checked on load, and is what every parity test reads."""

import io
import lzma
from pathlib import Path

import pytest
import torch

import tests.models.reference as reference

TESTS = Path(__file__).resolve().parents[2]


def test_golden_has_the_official_structure():
    golden = reference.golden()
    assert golden["about"].startswith("Golden vectors made by running the official DDR-Net")
    assert golden["inputs"]["imgs"].shape == (1, 3, 3, 128, 160)
    for kind, tensors in (("ddrnet", 298), ("casmvsnet", 238)):
        state_dict = golden[kind]["state_dict"]
        assert len(state_dict) == tensors
        assert {k: tuple(v.shape) for k, v in state_dict.items()} == reference.official_shapes(kind)
        assert set(golden[kind]["stages"]) == {"stage1", "stage2", "stage3"}
    assert golden["ddrnet"]["stages"]["stage2"]["depth_values"].shape == (1, 32, 64, 80)
    assert "uncertaintyMap" not in golden["ddrnet"]["stages"]["stage3"]


def _packed():
    return torch.load(io.BytesIO(lzma.decompress(reference.GOLDEN.read_bytes())), weights_only=True)


def _write(packed, path):
    buffer = io.BytesIO()
    torch.save(packed, buffer)
    path.write_bytes(lzma.compress(buffer.getvalue()))


def test_a_rebuilt_tensor_that_differs_from_the_original_fails_loudly(tmp_path, monkeypatch):
    packed = _packed()
    packed["imgs_seed"] = 1  # rebuilds other images than the official ones
    _write(packed, tmp_path / "golden.xz")
    monkeypatch.setattr(reference, "GOLDEN", tmp_path / "golden.xz")
    with pytest.raises(AssertionError, match=r"inputs/imgs .*\(SHA-256 mismatch\)"):
        reference._golden.__wrapped__()


def test_a_missing_file_is_an_error_not_a_skip(tmp_path, monkeypatch):
    monkeypatch.setattr(reference, "GOLDEN", tmp_path / "absent.xz")
    with pytest.raises(FileNotFoundError, match="vendored reference data missing"):
        reference._golden.__wrapped__()
    monkeypatch.setattr(reference, "HERE", tmp_path)
    with pytest.raises(FileNotFoundError, match="official_ddrnet_state_dict.txt"):
        reference._entries.__wrapped__("ddrnet")


def test_seeded_weights_follow_the_documented_rule():
    state_dict = reference.seeded_state_dict("casmvsnet", 2)
    torch.manual_seed(2)
    first = torch.randn(8, 3, 3, 3) * (2 / 27) ** 0.5
    assert torch.equal(state_dict["feature.conv0.0.conv.weight"], first)
    bn = state_dict["feature.conv0.0.bn.weight"]
    assert ((bn >= 0.5) & (bn < 1.5)).all() and state_dict["feature.conv0.0.bn.num_batches_tracked"] == 0


def _reads_shared(path: Path) -> bool:
    text = path.read_text()
    return '"shared"' in text or "shared/reference" in text


def test_no_test_reads_the_shared_folder_beside_the_checkout():
    this = Path(__file__).resolve()
    offenders = [str(p.relative_to(TESTS)) for p in TESTS.rglob("*.py") if p != this and _reads_shared(p)]
    assert not offenders
