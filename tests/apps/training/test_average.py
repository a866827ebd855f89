"""``mvsblocks average``: the uniform mean of several checkpoints' parameters.

Oracles: a naive per-key mean written out by hand, the invariant that the mean of copies of one
checkpoint is that checkpoint bitwise, and the loaders (``load_network``, ``--init-weights``) reading the
written file back.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import torch

from mvsblocks.apps.cli import main
from mvsblocks.apps.training import AverageConfig, average_weights, write_average
from mvsblocks.apps.training.initial_weights import read_initial_weights
from mvsblocks.apps.weights import load_network
from mvsblocks.models import CheckpointError, DDRNet, DDRNetConfig
from mvsblocks.settings import options_table, to_plain

pytestmark = pytest.mark.usefixtures("one_thread")

SMALL = DDRNetConfig(num_hypotheses=(8, 8, 8), feature_channels=4, regularizer_channels=(4, 4, 4), rem_channels=4)


def _model(seed: int, config: DDRNetConfig = SMALL) -> DDRNet:
    torch.manual_seed(seed)
    model = DDRNet(config)
    with torch.no_grad():  # BatchNorm statistics that differ between the checkpoints, like trained ones
        for name, buffer in model.named_buffers():
            if name.endswith("running_mean") or name.endswith("running_var"):
                buffer.copy_(torch.rand_like(buffer) + 0.5)
            elif name.endswith("num_batches_tracked"):
                buffer.fill_(10 * seed + 1)
    return model


def _save(path, model: DDRNet, **extra) -> str:
    torch.save({"config": to_plain(model.config), "model": model.state_dict(), **extra}, path)
    return str(path)


@pytest.fixture
def files(tmp_path):
    return [_save(tmp_path / f"m{seed}.pt", _model(seed)) for seed in (1, 2, 3)]


def test_the_mean_is_the_naive_per_key_mean_and_counters_come_from_the_first(files):
    states = [_model(seed).state_dict() for seed in (1, 2, 3)]
    config, mean = average_weights(files)
    assert config == SMALL and mean.keys() == states[0].keys()
    for key, first in states[0].items():
        if first.is_floating_point():
            expected = (states[0][key] + states[1][key] + states[2][key]) / 3
            torch.testing.assert_close(mean[key], expected, rtol=1e-6, atol=1e-7)
            assert mean[key].dtype == first.dtype
        else:
            assert torch.equal(mean[key], first), key
    assert any(not torch.equal(mean[k], states[0][k]) for k in mean if mean[k].is_floating_point())


def test_the_mean_of_copies_is_the_checkpoint_itself(files):
    _, mean = average_weights([files[1]] * 3)
    for key, value in _model(2).state_dict().items():
        assert torch.equal(mean[key], value), key


def test_the_written_file_loads_for_reconstruct_and_init_weights(files, tmp_path):
    out = write_average(files[:2], AverageConfig(out=str(tmp_path / "soup.pt")))
    _, mean = average_weights(files[:2])
    network = load_network(str(out), torch.device("cpu"))
    assert network.config == SMALL
    for key, value in network.state_dict().items():
        assert torch.equal(value, mean[key]), key
    weights = read_initial_weights(str(out))
    assert weights.config == SMALL and all(torch.equal(weights.state_dict[k], v) for k, v in mean.items())
    payload = torch.load(out, weights_only=True)
    assert payload["format"] == "mvsblocks.average/1" and payload["sources"] == files[:2]


def test_a_corrupted_average_is_refused_when_read(files, tmp_path):
    out = write_average(files[:2], AverageConfig(out=str(tmp_path / "soup.pt")))
    payload = torch.load(out, weights_only=True)
    key = next(k for k, v in payload["model"].items() if v.is_floating_point())
    payload["model"][key] = payload["model"][key] + 1.0
    torch.save(payload, out)
    with pytest.raises(CheckpointError, match="corrupted"):
        load_network(str(out), torch.device("cpu"))


def test_an_existing_output_is_kept_unless_forced(files, tmp_path):
    out = tmp_path / "soup.pt"
    out.write_bytes(b"mine")
    with pytest.raises(FileExistsError, match=r"soup.pt already exists; pass --force"):
        write_average(files[:2], AverageConfig(out=str(out)))
    assert out.read_bytes() == b"mine"
    write_average(files[:2], AverageConfig(out=str(out), force=True))
    assert torch.load(out, weights_only=True)["sources"] == files[:2]


def test_sources_that_cannot_be_averaged_are_refused_by_name(files, tmp_path):
    with pytest.raises(ValueError, match=r"`checkpoints` must name at least two checkpoints to average, got 1"):
        average_weights(files[:1])
    with pytest.raises(FileNotFoundError, match=r"`checkpoints`: '.*nothere.pt' is neither shipped weights"):
        average_weights([files[0], str(tmp_path / "nothere.pt")])
    other = _save(tmp_path / "other.pt", _model(4, SMALL.replace(range_scale=2.5)))
    with pytest.raises(
        ValueError, match=r"other.pt has another model config than .*: range_scale: this 2.5 vs the first 1.5"
    ):
        average_weights([files[0], other])
    bare = tmp_path / "bare.pt"
    torch.save(_model(5).state_dict(), bare)
    with pytest.raises(ValueError, match=r"bare.pt stores no model config"):
        average_weights([files[0], str(bare)])


def test_differing_keys_shapes_and_non_finite_means_are_refused(files, tmp_path):
    state = _model(6).state_dict()
    key = next(k for k, v in state.items() if v.dim() == 4)
    wrong = tmp_path / "shape.pt"
    torch.save({"config": to_plain(SMALL), "model": {**state, key: state[key][:1]}}, wrong)
    with pytest.raises(ValueError, match=rf"'{key}' is \(1, .*\) torch.float32 in .*shape.pt but"):
        average_weights([files[0], str(wrong)])
    missing = tmp_path / "missing.pt"
    torch.save({"config": to_plain(SMALL), "model": {k: v for k, v in state.items() if k != key}}, missing)
    with pytest.raises(ValueError, match=rf"'{key}' is in only one of"):
        average_weights([files[0], str(missing)])
    nan = tmp_path / "nan.pt"
    torch.save({"config": to_plain(SMALL), "model": {**state, key: torch.full_like(state[key], float("nan"))}}, nan)
    with pytest.raises(ValueError, match=r"the average has non-finite weights in \['" + key):
        average_weights([files[0], str(nan)])


def test_the_command_writes_the_mean_and_names_its_arguments(files, tmp_path, capsys):
    out = tmp_path / "soup.pt"
    assert main(["average", *files, "--out", str(out)]) == 0
    assert f"mean of 3 checkpoints written to {out}" in capsys.readouterr().out
    assert main(["average", *files, "--out", str(out)]) == 2
    assert "mvsblocks average: error: " in capsys.readouterr().err
    assert main(["average", files[0], "--out", str(tmp_path / "x.pt")]) == 2
    assert "CHECKPOINT: `checkpoints` must name at least two checkpoints" in capsys.readouterr().err
    assert main(["average", *files]) == 2
    assert "--out: `out` must name the file to write" in capsys.readouterr().err
    assert not (tmp_path / "x.pt").exists()


def test_docs_options_table_is_the_generated_one():
    text = (Path(__file__).parents[3] / "docs" / "training.md").read_text(encoding="utf-8")
    match = re.search(r"<!-- average-options:start -->\n(.*?)<!-- average-options:end -->", text, re.S)
    assert match, "docs/training.md lacks the average-options markers"
    assert match.group(1).strip() == options_table(AverageConfig).strip()
