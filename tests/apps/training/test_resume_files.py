"""What a resumed run finds in its folder: verified checkpoints, metrics without duplicates, no stale temporaries."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest
import torch

from mvsblocks.apps.cli import main
from mvsblocks.apps.training import read_training_checkpoint, train
from mvsblocks.apps.training.checkpoint import atomic_save
from mvsblocks.io.checksum import CHECKSUM_KEY, payload_digest
from tests._train_toy import TOY_CONFIG

TOY = TOY_CONFIG

pytestmark = pytest.mark.usefixtures("one_thread")


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


#: wall-clock measures, which differ from run to run (the rest of a line is bitwise the same)
WALL_CLOCK = {"time_s", "step_time_s", "data_wait_s", "data_wait_share"}


def _without_time(records: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in WALL_CLOCK} for r in records]


def test_resuming_an_older_checkpoint_drops_the_later_metrics(tmp_path):
    run = tmp_path / "run"
    train(TOY.replace(out=str(run)))
    full = _lines(run / "metrics.jsonl")
    assert [r["epoch"] for r in full] == [0, 1]
    with open(run / "metrics.jsonl", "a", encoding="utf-8") as handle:
        handle.write('{"epoch": 1, "step"')  # a line cut short by a crash
    train(TOY.replace(out=str(run), resume=str(run / "model_000000.ckpt"), force=True))
    again = _lines(run / "metrics.jsonl")
    assert [r["epoch"] for r in again] == [0, 1]  # epoch 1 once, not twice
    assert _without_time(again) == _without_time(full)  # the resumed run is the same run


def test_the_train_loss_of_an_epoch_resumed_inside_it_covers_the_whole_epoch(tmp_path):
    full = train(TOY.replace(out=str(tmp_path / "full")))
    split = tmp_path / "split"
    train(TOY.replace(out=str(split), max_steps=3))  # stops after batch 1 of epoch 2
    resumed = train(TOY.replace(out=str(split), resume=str(split)))
    assert resumed.metrics[-1]["train_loss"] == full.metrics[-1]["train_loss"]  # bitwise (one process)
    assert resumed.metrics[-1]["train_loss"] == sum(full.losses[2:]) / 2
    lines = _lines(split / "metrics.jsonl")
    assert [(r["epoch"], r["step"], r["epoch_complete"]) for r in lines] == [(0, 2, True), (1, 3, False), (1, 4, True)]


def test_stale_temporaries_of_a_killed_save_are_removed_on_resume(tmp_path):
    run = tmp_path / "run"
    train(TOY.replace(out=str(run), max_steps=2, val_every=0))
    # the names of mvsblocks.io.atomic_file's temporaries: .{name}.{12 hex digits}.partial
    stale = [".model_000001.ckpt.0123456789ab.partial", ".model_000000_step00000003.ckpt.deadbeef0123.partial"]
    stale += [".config.json.99cafef00d12.partial"]
    kept = [".notes.txt.0123456789ab.partial", "model_000001.ckpt.partial", ".model_000001.ckpt.x123456789ab.partial"]
    for name in stale + kept:
        (run / name).write_bytes(b"partial")
    (tmp_path / ".model_000001.ckpt.0123456789ab.partial").write_bytes(b"not in the run folder")
    train(TOY.replace(out=str(run), resume=str(run), val_every=0))
    names = {p.name for p in run.iterdir()}
    assert not names & set(stale)
    assert set(kept) <= names and (tmp_path / ".model_000001.ckpt.0123456789ab.partial").is_file()


def _flip_a_weight_byte(path: Path) -> None:
    payload = torch.load(path, weights_only=True)
    weight = max(payload["model"].values(), key=lambda t: t.numel() if t.is_floating_point() else 0)
    data = bytearray(path.read_bytes())
    start = data.find(weight.numpy().tobytes())
    assert start >= 0
    data[start + weight.numel() * 2] ^= 0x10
    path.write_bytes(bytes(data))


def test_a_corrupted_checkpoint_is_refused_naming_the_file(tmp_path, capsys):
    run = tmp_path / "run"
    train(TOY.replace(out=str(run), epochs=1, val_every=0))
    path = run / "model_000000.ckpt"
    payload = torch.load(path, weights_only=True)
    assert payload[CHECKSUM_KEY] == payload_digest(payload)
    _flip_a_weight_byte(path)
    torch.load(path, weights_only=True)  # torch itself reads it silently
    with pytest.raises(ValueError, match=rf"{path}.*corrupted"):
        read_training_checkpoint(path)
    with pytest.raises(ValueError, match="corrupted"):
        train(TOY.replace(resume=str(path), epochs=2, force=True))
    assert main(["train", "--resume", str(path), "--epochs", "2", "--force"]) == 2
    assert "corrupted" in capsys.readouterr().err


def test_a_checkpoint_without_a_checksum_still_loads_with_a_warning(tmp_path):
    run = tmp_path / "run"
    train(TOY.replace(out=str(run), epochs=1, val_every=0))
    payload = torch.load(run / "model_000000.ckpt", weights_only=True)
    del payload[CHECKSUM_KEY], payload["epoch_totals"], payload["skipped_steps"]
    older = tmp_path / "older" / "model_000000.ckpt"
    atomic_save(payload, older)
    with pytest.warns(UserWarning, match="no checksum"):
        assert read_training_checkpoint(older)["step"] == 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        result = train(TOY.replace(out=str(tmp_path / "older"), resume=str(older), val_every=0))
    assert (result.epoch, result.step) == (1, 4)


def test_the_model_loader_refuses_a_trainer_checkpoint_whose_content_changed(tmp_path):
    from mvsblocks.apps.training.checkpoint import atomic_save
    from mvsblocks.models import CheckpointError, load_checkpoint_file

    model = {"w": torch.arange(4.0)}
    payload = {"epoch": 0, "model": model, CHECKSUM_KEY: payload_digest({"epoch": 0, "model": model})}
    atomic_save(payload, tmp_path / "good.ckpt")
    assert torch.equal(load_checkpoint_file(tmp_path / "good.ckpt")["w"], model["w"])
    atomic_save({**payload, "model": {"w": torch.arange(4.0) + 1}}, tmp_path / "bad.ckpt")
    with pytest.raises(CheckpointError, match="bad.ckpt is corrupted"):
        load_checkpoint_file(tmp_path / "bad.ckpt")
